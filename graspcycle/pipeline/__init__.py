"""``graspcycle pipeline CONFIG``: every stage from calibration to the report, cached."""
