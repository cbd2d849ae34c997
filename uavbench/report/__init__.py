"""Reports: tables (Markdown + LaTeX) and figures, built from the results store alone."""
