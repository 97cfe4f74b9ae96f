"""ROS-style parameter files read without rclpy."""
from __future__ import annotations

import textwrap
import time

import pytest

from circhyd_ros.core.config_files import (MAX_PARAMETER_FILE_BYTES, flatten, node_values, read_parameter_file,
                                          split_groups)
from circhyd_ros.core.params import FilterParameters, ParameterError, TimingParameters
from circhyd_ros.ros.node_params import NODE_PARAMETER_GROUPS
from circhyd_ros.ros.node_params import load_node_groups as load_groups

FILTER_GROUPS = NODE_PARAMETER_GROUPS["angle_filter"]


def write(tmp_path, text, name="params.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_flatten_joins_nested_keys_with_dots():
    assert flatten({"a": {"b": 1, "c": {"d": [1, 2]}}, "e": "x"}) == {"a.b": 1, "a.c.d": [1, 2], "e": "x"}
    assert flatten({}) == {}


def test_read_parameter_file_flattens_each_node(tmp_path):
    path = write(tmp_path, """
        controller:
          ros__parameters:
            law: pid
            pid:
              kp: 2
              ki: 1.0e-3
            afsmc.c1: 5000.0
        /**:
          ros__parameters:
            timing:
              sample_period: 0.002
    """)
    files = read_parameter_file(path)
    assert files == {"controller": {"law": "pid", "pid.kp": 2, "pid.ki": 1.0e-3, "afsmc.c1": 5000.0},
                     "/**": {"timing.sample_period": 0.002}}


def test_exponents_without_a_dot_are_floats(tmp_path):
    """YAML 1.1 reads 1e-12 as a string; rcl (and this loader) read a float."""
    path = write(tmp_path, """
        controller:
          ros__parameters:
            afsmc:
              gamma_1: 1e-12
              gamma_2: 3E-8
    """)
    groups = load_groups([path], "controller")
    assert groups["afsmc"].gamma_1 == 1e-12 and groups["afsmc"].gamma_2 == 3e-8


def test_wildcard_first_then_the_node_itself(tmp_path):
    path = write(tmp_path, """
        /**:
          ros__parameters:
            timing:
              sample_period: 0.002
              computation_delay: 0.0005
        controller:
          ros__parameters:
            timing:
              sample_period: 0.004
        /left_hip/angle_filter:
          ros__parameters:
            filter:
              bandwidth_hz: 25.0
    """)
    controller = load_groups([path], "controller")
    assert controller["timing"] == TimingParameters(sample_period=0.004, computation_delay=0.0005)
    angle_filter = load_groups([path], "angle_filter")
    assert angle_filter["timing"] == TimingParameters(sample_period=0.002, computation_delay=0.0005)
    assert angle_filter["filter"].bandwidth_hz == 25.0
    plant = load_groups([path], "plant_sim")
    assert plant["timing"].sample_period == 0.002
    # node_values: the node's own entry wins whatever the order in the file
    files = {"controller": {"x": 1}, "/**": {"x": 0, "y": 0}}
    assert node_values(files, "controller") == {"x": 1, "y": 0}
    assert node_values(files, "plant_sim") == {"x": 0, "y": 0}


def test_later_files_override_earlier_ones(tmp_path):
    a = write(tmp_path, "angle_filter:\n  ros__parameters:\n    filter: {bandwidth_hz: 10.0, method: levant}\n", "a.yaml")
    b = write(tmp_path, "angle_filter:\n  ros__parameters:\n    filter: {bandwidth_hz: 30.0}\n", "b.yaml")
    f = load_groups([a, b], "angle_filter")["filter"]
    assert (f.bandwidth_hz, f.method) == (30.0, "levant")
    assert load_groups([], "angle_filter")["filter"] == FilterParameters()


def test_unknown_key_is_rejected_naming_it(tmp_path):
    path = write(tmp_path, """
        controller:
          ros__parameters:
            afsmc:
              c3: 1.0
            use_sim_time: true
            qos_overrides./cmd.publisher.depth: 5
    """)
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) for node controller: afsmc\.c3$"):
        load_groups([path], "controller")
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) for node angle_filter: filter\.bandwith_hz, gain"):
        split_groups("angle_filter", {"filter.bandwith_hz": 1.0, "gain": 2.0}, FILTER_GROUPS)
    loose = split_groups("angle_filter", {"filter.bandwith_hz": 1.0}, FILTER_GROUPS, strict=False)
    assert loose == {"": {}, "timing": {}, "filter": {}}


def test_mistyped_value_is_rejected_naming_it(tmp_path):
    path = write(tmp_path, """
        controller:
          ros__parameters:
            afsmc:
              c1: fast
    """)
    with pytest.raises(ParameterError, match=r"node controller, afsmc\.\*: c1 must be a number \(got 'fast'\)"):
        load_groups([path], "controller")
    out_of_range = write(tmp_path, "plant_sim:\n  ros__parameters:\n    sensor:\n      adc_bits: 2\n", "r.yaml")
    with pytest.raises(ParameterError, match=r"node plant_sim, sensor\.\*: adc_bits = 2 is below its minimum 4"):
        load_groups([out_of_range], "plant_sim")


def test_integer_for_a_float_parameter_is_accepted(tmp_path):
    path = write(tmp_path, "controller:\n  ros__parameters:\n    pid:\n      kp: 3\n")
    kp = load_groups([path], "controller")["pid"].kp
    assert kp == 3.0 and type(kp) is float


@pytest.mark.parametrize("text, message", [
    ("controller: [unclosed\n", "is not readable YAML"),
    ("key: {a: 1\n  b: 2\n", "is not readable YAML"),
    ("- just\n- a list\n", "top level must map node names to ros__parameters"),
    ("This is a plain text note, not a parameter file.\n", "top level must map node names"),
    ("import yaml\nprint(yaml)\n", "is not readable YAML|top level must map"),
    ("controller:\n  parameters:\n    a: 1\n", "entry 'controller' needs a 'ros__parameters' mapping"),
    ("controller: 3\n", "entry 'controller' needs a 'ros__parameters' mapping"),
])
def test_malformed_files_give_parameter_errors(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ParameterError, match=message) as info:
        read_parameter_file(path)
    assert str(path) in str(info.value)


def test_missing_and_empty_files(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ParameterError, match=r"parameter file .*nope\.yaml does not exist"):
        read_parameter_file(missing)
    with pytest.raises(ParameterError, match="does not exist"):
        load_groups([missing], "controller")
    assert read_parameter_file(write(tmp_path, "")) == {}


def test_binary_file_is_not_yaml(tmp_path):
    path = tmp_path / "image.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    with pytest.raises(ParameterError, match="is not readable YAML"):
        read_parameter_file(path)


def test_every_parse_error_is_one_line(tmp_path):
    path = write(tmp_path, "controller:\n  ros__parameters: {law: pid\n")
    with pytest.raises(ParameterError, match=r"is not readable YAML: .* at line \d+, column \d+") as info:
        read_parameter_file(path)
    assert "\n" not in str(info.value)


def test_oversized_file_is_refused_before_parsing(tmp_path):
    # Valid YAML, one list element too many bytes: refused by its size, not by its content.
    head = "controller:\n  ros__parameters:\n    reference:\n      sines_amplitudes_deg: ["
    body = head + ", ".join(["1.0"] * (MAX_PARAMETER_FILE_BYTES // 5)) + "]\n"
    assert len(body) > MAX_PARAMETER_FILE_BYTES
    path = write(tmp_path, body)
    started = time.perf_counter()
    with pytest.raises(ParameterError, match=rf"holds {len(body)} bytes, more than the {MAX_PARAMETER_FILE_BYTES}"):
        read_parameter_file(path)
    assert time.perf_counter() - started < 0.1
    with pytest.raises(ParameterError, match="more than the"):
        load_groups([path], "controller")


def test_a_file_at_the_size_limit_is_read(tmp_path):
    text = "controller:\n  ros__parameters:\n    law: pid\n"
    path = write(tmp_path, text + "#" * (MAX_PARAMETER_FILE_BYTES - len(text) - 1) + "\n")
    assert path.stat().st_size == MAX_PARAMETER_FILE_BYTES
    assert read_parameter_file(path) == {"controller": {"law": "pid"}}


def test_a_device_is_read_no_further_than_the_limit():
    with pytest.raises(ParameterError, match="more than the .* bytes a parameter file may hold"):
        read_parameter_file("/dev/zero")


def test_aliases_are_refused_as_rcl_refuses_them(tmp_path):
    # Each level names the one before twice: flattened, 2**20 entries.
    levels = ["a0: &a0 {x: 1, y: 1}"] + [f"a{i}: &a{i} {{p: *a{i - 1}, q: *a{i - 1}}}" for i in range(1, 20)]
    path = write(tmp_path, "controller:\n  ros__parameters:\n" + "".join(f"    {line}\n" for line in levels))
    with pytest.raises(ParameterError, match=r"anchors and aliases \(&name, \*name\) are not supported .* at line 3"):
        read_parameter_file(path)


def test_deep_nesting_is_one_line(tmp_path):
    path = write(tmp_path, "controller:\n  ros__parameters:\n    law: " + "[" * 50000 + "]" * 50000 + "\n")
    with pytest.raises(ParameterError, match="is not readable YAML") as info:
        read_parameter_file(path)
    assert "\n" not in str(info.value)
