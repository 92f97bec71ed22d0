"""Validation helpers of the frozen option dataclasses (from :mod:`edubot_opt.core.validate`)."""

from edubot_opt.core.validate import check_choice, check_count, check_number, check_range

__all__ = ["check_range", "check_choice", "check_count", "check_number"]
