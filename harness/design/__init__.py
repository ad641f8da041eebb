"""Section II as a product: design files (designs/NAME.toml) -> checked matrices -> controller and plant FMUs."""
from harness.design.synthesis import Design, load_design

__all__ = ["Design", "load_design"]
