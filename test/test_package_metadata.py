"""package.xml is well formed and declares every third-party/ROS module the package imports."""
import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE = 'circhyd_ros'

# Import name -> rosdep key, where they differ. ROS packages (rclpy, std_msgs, ...) are their
# own key and need no entry.
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
    'mcap': 'python3-mcap-pip',            # MCAP container library (rosbag2 storage format)
    'mcap_ros2': 'mcap-ros2-support',      # ROS 2 CDR (de)serialisation for MCAP
    'zstandard': 'python3-zstandard',      # zstd chunk compression (circhyd_ros.bag reader)
    'lz4': 'python3-lz4',                  # lz4 chunk compression (circhyd_ros.bag reader)
    'foxglove': 'python3-foxglove-sdk-pip',  # live_view: Foxglove WebSocket server
    'numba': 'python3-numba-pip',          # core.fast: the compiled closed loop
    'websockets': 'python3-websockets',
    'rosbags': 'python3-rosbags-pip',      # tests: an independent rosbag2 reader
    'dask': 'python3-dask-pip',            # the task graph library under distributed
    'distributed': 'python3-distributed-pip',  # --scheduler: campaigns on a Dask cluster
    'optuna': 'python3-optuna-pip',        # circhyd tune: gain search, its study storage and plots
}

# requirements.txt (PyPI distribution) -> the package.xml keys that install it for a ROS user.
# A runtime line must map to exec_depends, a build-and-test line to test/buildtool depends or to
# () with the reason in a comment (a tool the workspace provides, not a package dependency).
REQUIREMENT_KEYS = {
    'ros-jazzy-rclpy': ('rclpy',),
    'ros-jazzy-common-interfaces': ('sensor_msgs', 'std_msgs', 'std_srvs', 'diagnostic_msgs', 'rosgraph_msgs'),
    'numpy': ('python3-numpy',),
    'mcap': ('python3-mcap-pip',),
    'mcap-ros2-support': ('mcap-ros2-support',),
    'zstandard': ('python3-zstandard',),
    'lz4': ('python3-lz4',),
    'pyyaml': ('python3-yaml',),
    'matplotlib': ('python3-matplotlib',),
    'foxglove-sdk': ('python3-foxglove-sdk-pip',),
    'dask': ('python3-dask-pip',),
    'distributed': ('python3-distributed-pip',),
    'optuna': ('python3-optuna-pip',),
    'numba': ('python3-numba-pip',),
    'llvmlite': ('python3-numba-pip',),   # Numba's compiler back end: pip installs it with numba
    'setuptools': ('python3-setuptools',),
    'wheel': (),                          # pip's build backend helper; colcon does not need it
    'colcon-common-extensions': ('python3-colcon-common-extensions',),
    'pytest': ('python3-pytest',),
    'hypothesis': ('python3-hypothesis',),
    'websockets': ('python3-websockets',),
    'rosbags': ('python3-rosbags-pip',),
}

# Non-ROS keys that ros/rosdistro defines (rosdep/python.yaml, commit 8468e88, 2026-08-22); any
# other non-ROS key must be defined in rosdep/circhyd_ros.yaml.
UPSTREAM_KEYS = {'python3-numpy', 'python3-yaml', 'python3-matplotlib', 'mcap-ros2-support',
                 'python3-setuptools', 'python3-colcon-common-extensions', 'python3-pytest',
                 'python3-hypothesis', 'python3-websockets'}
ROS_PACKAGES = {'rclpy', 'sensor_msgs', 'std_msgs', 'std_srvs', 'rcl_interfaces', 'rosgraph_msgs',
                'diagnostic_msgs', 'builtin_interfaces', 'ament_index_python', 'launch', 'launch_ros',
                'ros2launch', 'lifecycle_msgs'}


def _package_xml():
    return ET.parse(REPO_ROOT / 'package.xml').getroot()


def _exec_depends(root, tags=('exec_depend', 'depend')):
    return {el.text.strip() for tag in tags for el in root.findall(tag)}


def _requirements():
    """{'runtime': [...], 'test': [...]}: requirements.txt names before / after '# build and test'."""
    sections = {'runtime': [], 'test': []}
    section = 'runtime'
    for line in (REPO_ROOT / 'requirements.txt').read_text().splitlines():
        if line.strip().lower().startswith('# build and test'):
            section = 'test'
        line = line.split('#', 1)[0].strip()
        if line:
            sections[section].append(re.split(r'[\[<>=!~; ]', line, maxsplit=1)[0].lower().replace('_', '-'))
    return sections


def _imported_top_level_modules():
    """{top-level module: [files]} for absolute imports anywhere under circhyd_ros/."""
    found = {}
    for path in sorted((REPO_ROOT / PACKAGE).rglob('*.py')):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split('.')[0], []).append(
                    str(path.relative_to(REPO_ROOT)))
    return found


def test_package_xml_format_and_identity():
    root = _package_xml()
    assert root.tag == 'package'
    assert root.get('format') == '3'
    assert root.findtext('name') == PACKAGE
    assert root.findtext('license') == 'Apache-2.0'
    assert root.findtext('export/build_type') == 'ament_python'
    assert root.find('maintainer') is not None and root.find('maintainer').get('email')
    setup_py = (REPO_ROOT / 'setup.py').read_text()
    assert f"version='{root.findtext('version')}'" in setup_py, 'setup.py/package.xml versions differ'


def test_every_imported_module_is_declared():
    depends = _exec_depends(_package_xml())
    stdlib = set(sys.stdlib_module_names) | {'__future__'}
    missing = []
    for module, files in sorted(_imported_top_level_modules().items()):
        if module in stdlib or module == PACKAGE:
            continue
        key = ROSDEP_KEYS.get(module, module)
        if key not in depends:
            missing.append(f'{module} (exec_depend {key}) imported by {files[0]}')
    assert not missing, 'undeclared dependencies:\n' + '\n'.join(missing)


def test_scanner_sees_core_dependencies():
    # Guards against the scan silently finding nothing (core uses numpy).
    assert 'numpy' in _imported_top_level_modules()


def test_every_requirement_has_a_package_xml_dependency():
    root = _package_xml()
    runtime = _exec_depends(root)
    other = _exec_depends(root, ('test_depend', 'buildtool_depend', 'build_depend', 'depend'))
    problems = []
    for section, names in _requirements().items():
        for name in names:
            if name not in REQUIREMENT_KEYS:
                problems.append(f'{name} ({section}): no entry in REQUIREMENT_KEYS')
                continue
            declared = runtime if section == 'runtime' else runtime | other
            problems += [f'{name} ({section}): package.xml lacks {key}'
                         for key in REQUIREMENT_KEYS[name] if key not in declared]
            if section == 'runtime' and not REQUIREMENT_KEYS[name]:
                problems.append(f'{name}: a runtime requirement needs an exec_depend')
    assert not problems, '\n'.join(problems)


def test_every_non_ros_key_resolves():
    """Each key is a ROS package, a ros/rosdistro key, or defined in rosdep/circhyd_ros.yaml
    (for Debian and Ubuntu), so that ``rosdep install --from-paths`` can resolve it."""
    import yaml

    local = yaml.safe_load((REPO_ROOT / 'rosdep' / 'circhyd_ros.yaml').read_text())
    keys = _exec_depends(_package_xml(), ('exec_depend', 'depend', 'test_depend', 'buildtool_depend',
                                          'build_depend'))
    unresolved = sorted(k for k in keys - ROS_PACKAGES - UPSTREAM_KEYS if k not in local)
    assert not unresolved, f'keys neither upstream nor in rosdep/circhyd_ros.yaml: {unresolved}'
    for key, rules in local.items():
        assert key not in UPSTREAM_KEYS, f'{key} is upstream: drop it from rosdep/circhyd_ros.yaml'
        assert {'debian', 'ubuntu'} <= set(rules), f'{key}: needs debian and ubuntu rules'
        assert key in keys, f'{key} is defined but not used by package.xml'
