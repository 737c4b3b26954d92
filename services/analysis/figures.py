"""The report's figures by name: the file stems ``report.py`` draws into ``figures/``, and the
names the server links and serves (it imports these, not the report and its matplotlib)."""

BEST_SO_FAR = "best_so_far"
EVERY_NEW_BEST_MINUS_END = "every_new_best_minus_end"
P_BEST_IDENTIFIED = "p_best_identified"
COMPLEXITY = "complexity"
WORKERS = "workers"
FIGURES = (BEST_SO_FAR, EVERY_NEW_BEST_MINUS_END, P_BEST_IDENTIFIED, COMPLEXITY, WORKERS)  # in the order drawn
# Drawn only when asked for (coopt report --designs): its stills replay designs in their simulators,
# seconds each, which the server's reports (redrawn as rows come in) do not pay; its dashboard shows
# the designs themselves, animated, through /experiments/{id}/designs/.
DESIGNS = "designs"
ON_REQUEST = (DESIGNS,)
