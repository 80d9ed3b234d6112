"""ndsmc_bag: the rosbag2 bag layer of ndsmc (writer, metadata, reader, ndsmc-bag), no ROS import.

The recorder and replay nodes depend on this package alone for bags, so a machine
running the nodes needs neither matplotlib nor the analysis. ``bagread`` reads a bag's
ndsmc topics back through the layouts of ``ndsmc_core.topics``, for the analysis.
"""
