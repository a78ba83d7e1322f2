"""Rewrite an l2m episode recording (Foxglove schemas) as a ROS 2 bag.

Usage: ros2_bag.py IN.mcap OUT.mcap VARIANT

Reads IN with the Python `mcap` reader and the decoders of `mcap_protobuf`
(the Foxglove channels) and `mcap_ros2` (the depth) and
writes OUT with `mcap-ros2-support`'s ROS 2 writer (CDR, `ros2msg`
schemas), as a robot's rosbag2 recording would hold the same frames:

- `a`: rgb8 colour, 32FC1 depth in metres, poses on /tf (odom -> base_link,
  one message per frame) under a static map -> odom and a static
  base_link -> camera_color_optical_frame on /tf_static; every stamp equal.
- `b`: bgr8 colour stamped 4 ms after its depth, 16UC1 depth in millimetres,
  poses on /odom (nav_msgs/msg/Odometry) instead of /tf, an unrelated
  topic beside them.
- `bad_encoding`: `a` with the colour images labelled yuv422.
- `bad_size`: `a` with a calibration one pixel wider than the images.
- `tilted`: `a` with the camera pitched down by 10 degrees.
- `half`: `a` from a camera of half the resolution: every second pixel of
  every second row, with the calibration to match (K halved).

Prints a JSON line: frames written, the episode's target, the camera.
"""

import array
import json
import math
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory
from mcap_ros2.writer import Writer

TIME = """builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec"""

HEADER = "================================================================================\nMSG: std_msgs/Header\n" + TIME

IMAGE = """std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data
""" + HEADER

CAMERA_INFO = """std_msgs/Header header
uint32 height
uint32 width
string distortion_model
float64[] d
float64[9] k
float64[9] r
float64[12] p
uint32 binning_x
uint32 binning_y
sensor_msgs/RegionOfInterest roi
================================================================================
MSG: sensor_msgs/RegionOfInterest
uint32 x_offset
uint32 y_offset
uint32 height
uint32 width
bool do_rectify
""" + HEADER

VECTOR_QUATERNION = """================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1
"""

TF_MESSAGE = """geometry_msgs/TransformStamped[] transforms
================================================================================
MSG: geometry_msgs/TransformStamped
std_msgs/Header header
string child_frame_id
geometry_msgs/Transform transform
================================================================================
MSG: geometry_msgs/Transform
geometry_msgs/Vector3 translation
geometry_msgs/Quaternion rotation
""" + VECTOR_QUATERNION + HEADER

ODOMETRY = """std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
================================================================================
MSG: geometry_msgs/PoseWithCovariance
geometry_msgs/Pose pose
float64[36] covariance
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
MSG: geometry_msgs/TwistWithCovariance
geometry_msgs/Twist twist
float64[36] covariance
================================================================================
MSG: geometry_msgs/Twist
geometry_msgs/Vector3 linear
geometry_msgs/Vector3 angular
""" + VECTOR_QUATERNION + HEADER

STRING = "string data"

T0 = 1_700_000_000 * 10**9
PERIOD = 100_000_000
CAMERA_FRAME = "camera_color_optical_frame"
# map -> odom: where the odometry started in the map.
MAP_ODOM = ((0.5, -0.2, 0.0), 0.3)


def stamp(t):
    return {"sec": t // 10**9, "nanosec": t % 10**9}


def header(t, frame):
    return {"stamp": stamp(t), "frame_id": frame}


def yaw_quaternion(yaw):
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def rotate(q, v):
    x, y, z, w = q
    p = (v[0], v[1], v[2], 0.0)
    r = qmul(qmul(q, p), (-x, -y, -z, w))
    return r[:3]


def odom_to_base(t_map_base, q_map_base):
    """odom -> base_link = inverse(map -> odom) * (map -> base_link)."""
    (tx, ty, tz), yaw = MAP_ODOM
    qi = yaw_quaternion(-yaw)
    d = (t_map_base[0] - tx, t_map_base[1] - ty, t_map_base[2] - tz)
    return rotate(qi, d), qmul(qi, q_map_base)


def transform(t, parent, child, tr, q):
    return {
        "header": header(t, parent),
        "child_frame_id": child,
        "transform": {
            "translation": {"x": tr[0], "y": tr[1], "z": tr[2]},
            "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]},
        },
    }


def main():
    src, dst, variant = sys.argv[1], sys.argv[2], sys.argv[3]
    assert variant in ("a", "b", "bad_encoding", "bad_size", "tilted", "half"), variant
    bad = variant if variant != "a" and variant != "b" else None
    if bad:
        variant = "a"
    steps = {}
    target = None
    with open(src, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory(), Ros2DecoderFactory()])
        for schema, channel, message, proto in reader.iter_decoded_messages(
            topics=["/camera/color/image_raw", "/camera/depth/image_raw",
                    "/camera/color/camera_info", "/tf"]
        ):
            steps.setdefault(message.log_time, {})[channel.topic] = proto
    with open(src, "rb") as f:
        reader = make_reader(f)
        for m in reader.iter_metadata():
            if m.name == "l2m.episode":
                target = json.loads(m.metadata["params"])["target"]

    with open(dst, "wb") as f:
        w = Writer(f)
        s_image = w.register_msgdef("sensor_msgs/msg/Image", IMAGE)
        s_info = w.register_msgdef("sensor_msgs/msg/CameraInfo", CAMERA_INFO)
        s_tf = w.register_msgdef("tf2_msgs/msg/TFMessage", TF_MESSAGE)
        s_odom = w.register_msgdef("nav_msgs/msg/Odometry", ODOMETRY)
        s_string = w.register_msgdef("std_msgs/msg/String", STRING)
        frames = 0
        static_written = False
        for k, step in enumerate(sorted(steps)):
            m = steps[step]
            rgb = m["/camera/color/image_raw"]
            depth = m["/camera/depth/image_raw"]
            info = m["/camera/color/camera_info"]
            tfs = {(t.parent_frame_id, t.child_frame_id): t for t in m["/tf"].transforms}
            base = tfs[("map", "base_link")]
            cam = tfs[("base_link", "camera")]
            t = T0 + k * PERIOD
            if not static_written:
                (ox, oy, oz), oyaw = MAP_ODOM
                r = cam.rotation
                q_cam = (r.x, r.y, r.z, r.w)
                if bad == "tilted":
                    half = 0.5 * math.radians(-10.0)
                    q_cam = qmul(q_cam, (math.sin(half), 0.0, 0.0, math.cos(half)))
                w.write_message(
                    "/tf_static", s_tf,
                    {"transforms": [
                        transform(t, "map", "odom", (ox, oy, oz), yaw_quaternion(oyaw)),
                        transform(t, "base_link", CAMERA_FRAME,
                                  (cam.translation.x, cam.translation.y, cam.translation.z),
                                  q_cam),
                    ]},
                    log_time=t, publish_time=t)
                static_written = True
            q = base.rotation
            tr, qo = odom_to_base(
                (base.translation.x, base.translation.y, base.translation.z),
                (q.x, q.y, q.z, q.w))
            if variant == "a":
                w.write_message("/tf", s_tf,
                                {"transforms": [transform(t, "odom", "base_link", tr, qo)]},
                                log_time=t, publish_time=t, sequence=k)
            else:
                w.write_message("/odom", s_odom, {
                    "header": header(t, "odom"),
                    "child_frame_id": "base_link",
                    "pose": {"pose": {
                        "position": {"x": tr[0], "y": tr[1], "z": tr[2]},
                        "orientation": {"x": qo[0], "y": qo[1], "z": qo[2], "w": qo[3]},
                    }, "covariance": [0.0] * 36},
                    "twist": {"twist": {"linear": {"x": 0.0, "y": 0.0, "z": 0.0},
                                        "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                              "covariance": [0.0] * 36},
                }, log_time=t, publish_time=t, sequence=k)
                w.write_message("/rosout_text", s_string, {"data": f"frame {k}"},
                                log_time=t, publish_time=t, sequence=k)
            assert rgb.encoding == "rgb8" and depth.encoding == "32FC1"
            if variant == "a":
                colour, encoding, step_bytes = bytes(rgb.data), "rgb8", rgb.step
                dbytes, dencoding, dstep = bytes(depth.data), "32FC1", depth.step
                t_rgb = t
                if bad == "bad_encoding":
                    encoding = "yuv422"
            else:
                px = bytearray(rgb.data)
                px[0::3], px[2::3] = px[2::3], px[0::3]
                colour, encoding, step_bytes = bytes(px), "bgr8", rgb.step
                metres = array.array("f")
                metres.frombytes(bytes(depth.data))
                mm = array.array("H", (0 if not (d > 0.0) else min(65535, round(d * 1000.0))
                                       for d in metres))
                dbytes, dencoding, dstep = mm.tobytes(), "16UC1", 2 * depth.width
                t_rgb = t + 4_000_000
            width, height = rgb.width, rgb.height
            k_matrix = list(info.K) if hasattr(info, "K") else list(info.k)
            p_matrix = list(info.P) if hasattr(info, "P") else list(info.p)
            if bad == "half":
                # Pixel (u, v) of the half camera is pixel (2u, 2v) of the
                # full one: u_full = 2 u_half, so fx and cx halve.
                colour = b"".join(colour[(2 * v * width + 2 * u) * 3:(2 * v * width + 2 * u) * 3 + 3]
                                  for v in range(height // 2) for u in range(width // 2))
                dbytes = b"".join(dbytes[(2 * v * width + 2 * u) * 4:(2 * v * width + 2 * u) * 4 + 4]
                                  for v in range(height // 2) for u in range(width // 2))
                width, height = width // 2, height // 2
                step_bytes, dstep = 3 * width, 4 * width
                for i in (0, 2, 4, 5):
                    k_matrix[i] /= 2.0
                for i in (0, 2, 5, 6):
                    p_matrix[i] /= 2.0
            w.write_message("/camera/color/image_raw", s_image, {
                "header": header(t_rgb, CAMERA_FRAME), "height": height,
                "width": width, "encoding": encoding, "is_bigendian": 0,
                "step": step_bytes, "data": colour,
            }, log_time=t_rgb, publish_time=t_rgb, sequence=k)
            w.write_message("/camera/depth/image_raw", s_image, {
                "header": header(t, CAMERA_FRAME), "height": height,
                "width": width, "encoding": dencoding, "is_bigendian": 0,
                "step": dstep, "data": dbytes,
            }, log_time=t, publish_time=t, sequence=k)
            w.write_message("/camera/color/camera_info", s_info, {
                "header": header(t_rgb, CAMERA_FRAME), "height": height,
                "width": width + (bad == "bad_size"), "distortion_model": "plumb_bob",
                "d": [0.0] * 5, "k": k_matrix,
                "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                "p": p_matrix,
                "binning_x": 0, "binning_y": 0,
                "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0,
                        "do_rectify": False},
            }, log_time=t_rgb, publish_time=t_rgb, sequence=k)
            frames += 1
        w.finish()
    print(json.dumps({"frames": frames, "target": target}))


if __name__ == "__main__":
    main()
