"""`jaxcilia calibrate`: bead traces → β (µm/V) and k_T (pN/µm) per session (calibration CSV)."""


def register(app, simulate_app) -> None:
    pass
