"""The report: verdicts on the paper's claims, figures, the intro's answer, notebook parameters and the book build."""
