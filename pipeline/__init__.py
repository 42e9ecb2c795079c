"""Washout Workbench pipeline: scenario → washout → CLIK → virtual IMU → metrics (no GUI imports)."""
