"""ROS 2 message definitions (concatenated with their dependencies, as rosbag2 stores them)."""

TIME = """int32 sec
uint32 nanosec"""

HEADER = f"""builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
{TIME}"""

JOINT_STATE = f"""std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
{HEADER}"""

POSE_STAMPED = f"""std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: std_msgs/Header
{HEADER}
================================================================================
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w"""

STRING = "string data"

COMPRESSED_IMAGE = f"""std_msgs/Header header
string format
uint8[] data
================================================================================
MSG: std_msgs/Header
{HEADER}"""
