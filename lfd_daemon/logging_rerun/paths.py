"""Rerun entity paths (DESIGN.md, stable). Image-space data lives under the camera's pinhole,
3-D hand data under the camera transform, robot data under `world`."""

WORLD = "world"
CAMERA = "world/camera"
IMAGE = "world/camera/image"
COLOR = "world/camera/image/color"
DEPTH = "world/camera/image/depth"
LANDMARKS2D = "world/camera/image/landmarks2d"
HAND = "world/camera/hand"
LANDMARKS3D = "world/camera/hand/landmarks3d"
TIP_RAW = "world/camera/hand/tip/raw"
TIP_FILTERED = "world/camera/hand/tip/filtered"
HAND_FRAME = "world/camera/hand/frame"  # the filtered hand orientation, a triad on the palm
HAND_SPEED = "hand/speed"
HAND_APERTURE = "hand/aperture"  # filtered thumb tip → index tip (m): the pinch
HAND_LOST = "hand/lost"  # a marker per frame without a hand
VOICE_WORDS = "voice/words"
SEGMENTS = "segments"
SKILLS = "skills"
ROBOT = "world/robot"
HEALTH = "health"
LINKS = "world/robot/links"
SCENE = "world/scene"  # table, object: the MuJoCo scene outside the arm
EE = "world/robot/ee"
TARGET = "world/robot/target"
TARGET_TRAIL = "world/robot/target/trail"
TRACKING_ERROR = "world/robot/tracking_error"
GRIPPER = "world/robot/gripper_width"
STATUS = "status"
