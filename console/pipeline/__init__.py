"""The pure control path: hand frame -> target pose -> joints -> smoothed command.

Nothing here knows about threads, sockets or the UI; every stage is a small unit that
takes plain values and its parameters, so it can be tested and benchmarked alone.
"""
