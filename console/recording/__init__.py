"""Recording runs to MCAP with ROS 2 (CDR) message encoding, for Foxglove and PlotJuggler."""
