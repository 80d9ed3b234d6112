"""ndsmc_core: neural-observer sliding mode control, no ROS import."""

__version__ = '0.1.0'
