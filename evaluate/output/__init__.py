"""The generic writers of a results directory: tables (:mod:`~evaluate.output.tables`), figures
(:mod:`~evaluate.output.figures`), the run report (:mod:`~evaluate.output.report`) and the directory itself
(:mod:`~evaluate.output.writer`). They import the engine and the metrics, never a study."""
