"""The report's figures by name: the file stems ``report.py`` draws into ``figures/``, and the
names the server links and serves (it imports these, not the report and its matplotlib)."""

BEST_SO_FAR = "best_so_far"
EVERY_NEW_BEST_MINUS_END = "every_new_best_minus_end"
P_BEST_IDENTIFIED = "p_best_identified"
COMPLEXITY = "complexity"
WORKERS = "workers"
FIGURES = (BEST_SO_FAR, EVERY_NEW_BEST_MINUS_END, P_BEST_IDENTIFIED, COMPLEXITY, WORKERS)  # in the order drawn
