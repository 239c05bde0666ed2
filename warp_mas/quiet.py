"""Silence Warp's start-up banner and per-module load lines (Warp 1.19: ``config.log_level``)."""


def quiet_warp():
    import warp as wp

    if hasattr(wp, "LOG_WARNING") and hasattr(wp.config, "log_level"):
        wp.config.log_level = wp.LOG_WARNING
    wp.config.quiet = True
