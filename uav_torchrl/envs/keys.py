"""Tensordict key names of the UAV environment (SPEC 1.2 and 1.5). They are a contract: use these
constants rather than spelling the keys out."""

ACTION = "action"
MOVE = ("action", "move")
SCHEDULE = ("action", "schedule")
OFFLOAD = ("action", "offload")

OBSERVATION = "observation"
SCHEDULE_MASK = "schedule_mask"

POSITION = ("state", "position")
SPEED = ("state", "speed")
HEADING = ("state", "heading")
ENERGY = ("state", "energy")
MODE = ("state", "mode")
AOI = ("state", "aoi")
SN_AGE = ("state", "sn_age")
SN_HAS_PACKET = ("state", "sn_has_packet")
UAV_AGE = ("state", "uav_age")
UAV_HAS_PACKET = ("state", "uav_has_packet")
SENSORS = ("state", "sensors")
SENSOR_MASK = ("state", "sensor_mask")
T = ("state", "t")

INFO_ENERGY = ("info", "energy")
INFO_RESTORING = ("info", "restoring")

REWARD = "reward"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
