"""Results to files and to words: branch files and stability reports.

:mod:`~edubot_opt.io.persistence` (checksummed branch JSON, resume) and
:mod:`~edubot_opt.io.report` (Markdown stability reports with a simulated
confirmation).
"""
