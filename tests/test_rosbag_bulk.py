"""The rosbag2 export written in bulk (issue 23) and what a viewer needs from it (issue 21 item 2).

Oracles: rosbags' own CDR serialiser (message by message, against the bulk bytes), the ``mcap`` library's reader
with ``mcap-ros2-support``'s CDR decoder (a second, independent implementation of both formats), pinocchio's
forward kinematics (against the chain of /tf transforms), and backward differences computed here by hand.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.kinematics.robots import load_robot
from pipeline.programs.export import export_program
from pipeline.programs.program import ProgramParams, build_program
from pipeline.programs.rosbag import write
from pipeline.programs.rundir import RunData

PERIOD = 0.002
START_NS = 1_765_000_000_123_000_000  # 2025-12-06, an arbitrary real time
RIG = {"tracking": {"delay_s": 0.006, "natural_frequency_hz": [12.0] * 6, "damping": [0.7] * 6}}


def lagging_run(robot_name: str = "smart_six", duration: float = 1.5) -> RunData:
    """A moving replay with a rig tracking model: the predicted arm lags the command over the whole program."""
    robot = load_robot(robot_name)
    t = np.arange(int(round(duration / PERIOD)) + 1) * PERIOD
    q = robot.neutral_q + 0.05 * np.sin(2 * np.pi * 0.7 * t[:, None] + np.arange(6))
    reference = np.zeros((t.size, 6))
    reference[:, 2] = 9.81
    reference[:, 0] = np.sin(t)
    return RunData(robot=robot_name, t=t, period=PERIOD, command=q, source="cmd", reference_imu=reference,
                   predicted_imu=reference, predicted_imu_source="rep", rig=RIG, name="lagging",
                   speed=np.full(t.size, 10.0))


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object, RunData]:
    from pipeline.programs.odometer import odometer_signals

    run = lagging_run()
    program = build_program(run, ProgramParams(fade=0.4, dwell=0.2))
    folder = tmp_path_factory.mktemp("bulk") / "bag"
    write(program, folder, run=run, odometer=odometer_signals(program, run), start_ns=START_NS)
    return folder, program, run


def mcap_messages(folder: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message of the bag's MCAP file, decoded by the mcap library (not by rosbags)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (path,) = folder.glob("*.mcap")
    out: dict[str, list[tuple[int, object]]] = {}
    with path.open("rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def test_bulk_cdr_is_byte_identical_to_rosbags(bag) -> None:
    """Every 97th message of each bulk topic, serialised again by rosbags from the values, is the same bytes."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    folder, _, _ = bag
    store = get_typestore(Stores.ROS2_HUMBLE)
    checked = 0
    with Reader(folder) as reader:
        for k, (connection, _, raw) in enumerate(reader.messages()):
            if k % 97:
                continue
            message = store.deserialize_cdr(raw, connection.msgtype)
            assert bytes(store.serialize_cdr(message, connection.msgtype)) == bytes(raw), connection.topic
            checked += 1
    assert checked > 50


def test_mcap_library_reads_every_topic_with_real_time_and_end_velocity(bag) -> None:
    folder, program, run = bag
    messages = mcap_messages(folder)
    n = program.n
    for topic in ("/joint_states/command", "/joint_states", "/imu/predicted", "/odometry/wheels"):
        assert len(messages[topic]) == n, topic
    replay = program.phase("replay")
    assert len(messages["/imu/reference"]) == replay.stop - replay.start
    stamps = np.array([s for s, _ in messages["/joint_states"]])
    np.testing.assert_array_equal(stamps, START_NS + np.arange(n) * 2_000_000)
    header = messages["/joint_states"][5][1].header.stamp
    assert header.sec * 10**9 + header.nanosec == stamps[5]
    qa = np.array([m.position for _, m in messages["/joint_states"]])
    np.testing.assert_array_equal(qa, program.predicted)
    velocity = np.array([m.velocity for _, m in messages["/joint_states"]])
    last = (program.predicted[-1] - program.predicted[-2]) / PERIOD  # by hand: backward difference
    np.testing.assert_allclose(velocity[-1], last, rtol=1e-12, atol=0)
    assert np.max(np.abs(last)) > 1e-6  # the lagging arm is still moving at the end: not a 0 written over it
    middle = n // 2
    np.testing.assert_allclose(velocity[middle], (qa[middle + 1] - qa[middle - 1]) / (2 * PERIOD), rtol=1e-12)
    reference = np.array([[m.linear_acceleration.x, m.angular_velocity.z] for _, m in messages["/imu/reference"]])
    np.testing.assert_array_equal(reference[:, 0], run.reference_imu[:, 0])

    info = json.loads(messages["/program/info"][0][1].data)
    assert info["starting_time_ns"] == START_NS
    import yaml

    metadata = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert metadata["starting_time"]["nanoseconds_since_epoch"] == START_NS
    assert metadata["duration"]["nanoseconds"] == (n - 1) * 2_000_000
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in metadata["topics_with_message_count"]}
    assert counts["/joint_states"] == n and counts["/robot_description"] == 1
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in metadata["topics_with_message_count"]}
    assert "durability: 1" in qos["/tf_static"] and "durability: 1" in qos["/robot_description"]  # latched


def test_tf_chain_reaches_the_flange_where_pinocchio_puts_it(bag) -> None:
    """/tf_static + /tf composed from the URDF root to the flange equal pinocchio's forward kinematics of the
    predicted joints at that time; /robot_description is the robot's URDF."""
    import pinocchio as pin

    folder, program, _ = bag
    messages = mcap_messages(folder)
    robot = load_robot("smart_six")
    description = messages["/robot_description"][0][1].data
    assert description == robot.spec.urdf_path.read_text(encoding="utf-8")  # no meshes to rewrite here
    static = {t.child_frame_id: t for t in messages["/tf_static"][0][1].transforms}
    assert "imu_sensor" in static and static["imu_sensor"].header.frame_id == robot.spec.flange_frame
    k = 7  # the 8th /tf message: program row 70
    stamp, tf = messages["/tf"][k]
    row = (stamp - START_NS) // 2_000_000
    assert row == 70
    assert len(messages["/tf"]) == (program.n - 1) // 10 + 1
    edges = {t.child_frame_id: t for t in [*tf.transforms, *static.values()]}

    def pose(frame: str) -> pin.SE3:
        if frame not in edges:
            return pin.SE3.Identity()
        t = edges[frame].transform
        here = pin.SE3(pin.Quaternion(t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z).matrix(),
                       np.array([t.translation.x, t.translation.y, t.translation.z]))
        return pose(edges[frame].header.frame_id) * here

    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(program.predicted[row]))
    expected = data.oMf[model.getFrameId(robot.spec.flange_frame)]
    got = pose(robot.spec.flange_frame)
    np.testing.assert_allclose(got.translation, expected.translation, atol=1e-12)
    np.testing.assert_allclose(got.rotation, expected.rotation, atol=1e-12)


def test_export_program_bag_starts_now_and_rosbags_reads_it(tmp_path: Path) -> None:
    import time

    from pipeline.programs.rosbag import read_topics

    before = time.time_ns()
    exported = export_program(lagging_run(duration=0.6), "rosbag2", tmp_path / "bag", ProgramParams(fade=0.2,
                                                                                                    dwell=0.1))
    messages = read_topics(tmp_path / "bag", ("/joint_states/command",))
    first = messages["/joint_states/command"][0][0]
    assert before - 1_000_000 <= first <= time.time_ns()
    assert len(messages["/joint_states/command"]) == exported.program.n


def test_an_empty_chunk_writes_nothing_and_the_file_still_reads(tmp_path: Path) -> None:
    """``write_rows`` with no time steps (a channel's empty slice) adds no chunk: the bytes are those of the same
    file without that call, and the ``mcap`` library reads back exactly the rows written, in order."""
    from mcap.reader import make_reader

    from pipeline.programs.mcapbulk import McapBulkWriter

    def write_file(path: Path, with_empty: bool) -> None:
        with path.open("wb") as handle:
            writer = McapBulkWriter(handle)
            schema = writer.add_schema("std_msgs/msg/UInt8", "ros2msg", b"uint8 data")
            channel = writer.add_channel("/bytes", schema, "cdr", {})
            if with_empty:
                writer.write_rows(np.empty(0, dtype=np.uint64), [(channel, np.empty((0, 5), dtype=np.uint8))])
            writer.write_rows(np.array([10, 20, 30], dtype=np.uint64),
                              [(channel, np.arange(15, dtype=np.uint8).reshape(3, 5))])
            writer.close()

    write_file(tmp_path / "empty.mcap", with_empty=True)
    write_file(tmp_path / "plain.mcap", with_empty=False)
    assert (tmp_path / "empty.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()
    with (tmp_path / "empty.mcap").open("rb") as handle:
        reader = make_reader(handle)
        rows = [(message.log_time, message.data) for _, _, message in reader.iter_messages()]
        statistics = reader.get_summary().statistics
    assert (statistics.message_count, statistics.schema_count, statistics.channel_count) == (3, 1, 1)
    assert (statistics.attachment_count, statistics.metadata_count, statistics.chunk_count) == (0, 0, 1)
    assert (statistics.message_start_time, statistics.message_end_time) == (10, 30)
    assert statistics.channel_message_counts == {1: 3}
    assert rows == [(10 * (k + 1), bytes(range(5 * k, 5 * k + 5))) for k in range(3)]


@pytest.mark.parametrize("extra", [8, -4])
def test_a_layout_whose_size_moves_with_a_value_is_refused(extra: int) -> None:
    """A message that grows (or shrinks) when a field is non-zero has no fixed layout: ValueError naming the
    field, though the probe is found once; the same message at a fixed size has one, and fill() writes it."""
    import struct

    from pipeline.programs.cdrbulk import fill, fixed_layout

    def build(sec: int, nanosec: int, values):  # noqa: ANN001, ANN202
        return sec, nanosec, np.asarray(values["x"], dtype="<f8")

    def serialize(message, moving: bool = True) -> bytes:  # noqa: ANN001
        sec, nanosec, x = message
        padding = 8 + extra if moving and np.any(x) else 8  # the values' bytes stay whole: the probe is found once
        return struct.pack("<II", sec, nanosec) + b"\x01" * padding + x.tobytes()

    with pytest.raises(ValueError, match="field 'x' is not at one fixed place"):
        fixed_layout(serialize, build, {"x": 3})
    layout = fixed_layout(lambda m: serialize(m, moving=False), build, {"x": 3})
    values = np.array([[1.5, -2.0, 3.25], [0.0, 7.0, -1.0]])
    stamps = np.array([1_700_000_000_000_000_123, 1_700_000_000_002_000_123])
    rows = fill(layout, stamps, {"x": values})
    for row, stamp, x in zip(rows, stamps, values, strict=True):
        sec, nanosec = divmod(int(stamp), 1_000_000_000)
        assert row.tobytes() == serialize((sec, nanosec, x), moving=False)


def test_the_reference_stream_is_the_run_in_every_block(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """With blocks of 64 cycles (the real 2 000: same code, a short run spans several), the /imu/reference
    messages are the run's reference sample for sample, whichever block of the replay they were written in."""
    from pipeline.programs import rosbag
    from pipeline.programs.rosbag import TOPIC_IMU_REFERENCE

    monkeypatch.setattr(rosbag, "BLOCK_STEPS", 64)
    run = lagging_run(duration=0.6)
    program = build_program(run, ProgramParams(fade=0.2, dwell=0.1))
    folder = tmp_path / "bag"
    write(program, folder, run=run, start_ns=START_NS)
    reference = mcap_messages(folder)[TOPIC_IMU_REFERENCE]
    assert len(reference) == run.t.size
    fx = np.array([m.linear_acceleration.x for _, m in reference])
    fz = np.array([m.linear_acceleration.z for _, m in reference])
    np.testing.assert_array_equal(fx, run.reference_imu[:, 0])
    np.testing.assert_array_equal(fz, run.reference_imu[:, 2])


def test_urdf_joint_transforms_against_scipy_rotations():
    """The /tf arithmetic on its own, against scipy's rotations (an independent implementation): the URDF rpy as
    R = Rz(yaw)·Ry(pitch)·Rx(roll); a revolute joint's child pose origin·Rot(axis, q); a prismatic joint translates
    by origin_rotation·axis·q; a joint without origin or axis takes the URDF defaults (0 and x), an axis is
    normalised, a transmission's joint reference is not a joint; a 2-number origin is refused."""
    from scipy.spatial.transform import Rotation

    from pipeline.programs.urdftf import fixed_transform, moving_transforms, rpy_quaternion, urdf_joints

    rpy = (0.3, -0.7, 1.9)
    np.testing.assert_allclose(rpy_quaternion(*rpy), Rotation.from_euler("xyz", rpy).as_quat(), atol=1e-12)
    text = """<robot name="r">
      <link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.7 1.9"/><axis xyz="0 0 2"/></joint>
      <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
        <origin xyz="1 2 3" rpy="0 0 1.5707963267948966"/><axis xyz="1 0 0"/></joint>
      <joint name="j3" type="fixed"><parent link="c"/><child link="d"/></joint>
      <transmission name="t"><joint name="j1"/></transmission>
    </robot>"""
    j1, j2, j3 = urdf_joints(text)
    assert (j1.name, j1.kind, j1.parent, j1.child, j1.axis) == ("j1", "revolute", "a", "b", (0.0, 0.0, 1.0))
    q = np.array([0.0, 0.4, -1.2])
    pose = moving_transforms(j1, q)
    np.testing.assert_allclose(pose[:, :3], np.tile([0.1, -0.2, 0.3], (3, 1)))
    expected = Rotation.from_euler("xyz", rpy) * Rotation.from_rotvec(np.outer(q, [0.0, 0.0, 1.0]))
    np.testing.assert_allclose(pose[:, 3:] * np.sign(pose[:, 6:7]), expected.as_quat() * np.sign(
        expected.as_quat()[:, 3:4]), atol=1e-12)
    slide = moving_transforms(j2, np.array([0.0, 0.5]))
    np.testing.assert_allclose(slide[:, :3], [[1.0, 2.0, 3.0], [1.0, 2.5, 3.0]], atol=1e-12)  # x of b → y of a
    np.testing.assert_allclose(np.abs(slide[:, 3:]), np.tile([0, 0, np.sqrt(0.5), np.sqrt(0.5)], (2, 1)), atol=1e-12)
    assert (j3.xyz, j3.quaternion, j3.axis) == ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (1.0, 0.0, 0.0))
    np.testing.assert_array_equal(fixed_transform(j1), [0.1, -0.2, 0.3, *rpy_quaternion(*rpy)])
    with pytest.raises(ValueError, match="three numbers"):
        urdf_joints(text.replace('xyz="1 2 3"', 'xyz="1 2"'))
