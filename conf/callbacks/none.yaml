# No callbacks (e.g. for fast_dev_run).
