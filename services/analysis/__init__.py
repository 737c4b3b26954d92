"""What a finished (or running) experiment's log says: statistics, the report's figures, the study's own curves.

Reads Parquet only; imports nothing of the service, so a log can be analysed anywhere.
"""

LOG_NAME = "evaluations.parquet"  # an experiment's log in its folder, as coopt run and coopt serve write it
# What the report writes beside it (report.py; its figures' names in figures.py), which coopt run
# names and the server serves.
FIGURES_FOLDER = "figures"
SUMMARY_NAME = "summary.md"
SUMMARY_TABLE_NAME = "summary.csv"
RENDERS_FOLDER = "renders"  # what coopt render (services/render.py) writes beside them, which the server serves too
