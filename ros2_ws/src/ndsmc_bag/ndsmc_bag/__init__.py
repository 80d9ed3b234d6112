"""ndsmc_bag: the rosbag2 MCAP bag layer of ndsmc (writer, metadata, ndsmc-bag), no ROS import.

The recorder and replay nodes depend on this package alone for bags, so a machine
running the nodes needs neither matplotlib nor the analysis.
"""
