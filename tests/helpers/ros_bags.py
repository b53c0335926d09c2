"""Small ROS recordings built in code, for the import tests: one NavSatFix track written as a
ROS 1 bag, a ROS 2 bag (sqlite3 or MCAP storage) by ``rosbags``, or a plain MCAP file by the
MCAP project's own ROS 2 writer (``mcap_ros2``, as Foxglove's tools write them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

NAVSATFIX = "sensor_msgs/msg/NavSatFix"
EPOCH = 1_700_000_000  # header stamps in the epoch, as a receiver gives them [s]
# NavSatStatus codes of each NMEA quality, and the σ a driver reports (nmea_navsat_driver: HDOP · epe)
STATUS = {0: -1, 1: 0, 2: 1, 4: 2, 5: 2}
SIGMA = {0: 0.0, 1: 4.0, 2: 0.1, 4: 0.02, 5: 4.0}


def fix_fields(t: float, lat: float, lon: float, quality: int) -> dict:
    """A NavSatFix as plain values (ROS 2 field names)."""
    ns = int(round(t * 1e9))
    sigma = SIGMA[int(quality)]
    cov = np.zeros(9)
    cov[[0, 4, 8]] = sigma**2, sigma**2, (2 * sigma) ** 2
    return {"sec": EPOCH + ns // 1_000_000_000, "nanosec": ns % 1_000_000_000, "lat": float(lat), "lon": float(lon),
            "status": STATUS[int(quality)], "cov": cov, "cov_type": 2 if quality else 0}


def _rosbags_msg(typestore, f: dict, ros1: bool):
    T = typestore.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Status, Fix = T["sensor_msgs/msg/NavSatStatus"], T["sensor_msgs/msg/NavSatFix"]
    header = Header(seq=0, stamp=Time(sec=f["sec"], nanosec=f["nanosec"]), frame_id="gps") if ros1 else \
        Header(stamp=Time(sec=f["sec"], nanosec=f["nanosec"]), frame_id="gps")
    return Fix(header=header, status=Status(status=f["status"], service=1), latitude=f["lat"], longitude=f["lon"],
               altitude=45.0, position_covariance=f["cov"], position_covariance_type=f["cov_type"])


def _stamp_ns(f: dict) -> int:
    return f["sec"] * 1_000_000_000 + f["nanosec"]


def write_ros1(path: Path, fixes: list[dict], topic: str = "/gps/fix", extra_topic: str | None = "/imu/data") -> Path:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as w:
        conn = w.add_connection(topic, NAVSATFIX, typestore=ts)
        if extra_topic:
            imu = w.add_connection(extra_topic, "sensor_msgs/msg/Imu", typestore=ts)
            w.write(imu, _stamp_ns(fixes[0]), ts.serialize_ros1(_imu(ts, True), "sensor_msgs/msg/Imu"))
        for f in fixes:
            w.write(conn, _stamp_ns(f), ts.serialize_ros1(_rosbags_msg(ts, f, True), NAVSATFIX))
    return path


def write_ros2(path: Path, fixes: list[dict], storage: str = "sqlite3", topic: str = "/gps/fix",
               extra_topic: str | None = "/imu/data") -> Path:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection(topic, NAVSATFIX, typestore=ts)
        if extra_topic:
            imu = w.add_connection(extra_topic, "sensor_msgs/msg/Imu", typestore=ts)
            w.write(imu, _stamp_ns(fixes[0]), ts.serialize_cdr(_imu(ts, False), "sensor_msgs/msg/Imu"))
        for f in fixes:
            w.write(conn, _stamp_ns(f), ts.serialize_cdr(_rosbags_msg(ts, f, False), NAVSATFIX))
    return path


def write_plain_mcap(path: Path, fixes: list[dict], topic: str = "/gps/fix") -> Path:
    """An MCAP file written by ``mcap_ros2`` from the message definition text, not by rosbags."""
    from mcap_ros2.writer import Writer
    from rosbags.typesys import Stores, get_typestore

    msgdef = get_typestore(Stores.ROS2_HUMBLE).generate_msgdef(NAVSATFIX, ros_version=2)[0]
    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef(NAVSATFIX, msgdef)
        for f in fixes:
            msg = {"header": {"stamp": {"sec": f["sec"], "nanosec": f["nanosec"]}, "frame_id": "gps"},
                   "status": {"status": f["status"], "service": 1}, "latitude": f["lat"], "longitude": f["lon"],
                   "altitude": 45.0, "position_covariance": [float(c) for c in f["cov"]],
                   "position_covariance_type": f["cov_type"]}
            w.write_message(topic, schema, msg, log_time=_stamp_ns(f), publish_time=_stamp_ns(f))
        w.finish()
    return path


def _imu(ts, ros1: bool):
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Q, V = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Vector3"]
    h = Header(seq=0, stamp=Time(sec=EPOCH, nanosec=0), frame_id="imu") if ros1 else Header(stamp=Time(sec=EPOCH, nanosec=0), frame_id="imu")
    z = np.zeros(9)
    return T["sensor_msgs/msg/Imu"](header=h, orientation=Q(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=z,
                                    angular_velocity=V(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=z,
                                    linear_acceleration=V(x=0.0, y=0.0, z=9.8), linear_acceleration_covariance=z)
