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
}

# Modules without a rosdep key: they cannot be an exec_depend, so they must come from PyPI
# through requirements.txt instead (import name -> PyPI distribution).
NO_ROSDEP_KEY = {
    'mcap': 'mcap',                    # MCAP container library (rosbag2 storage format)
    'mcap_ros2': 'mcap-ros2-support',  # ROS 2 CDR (de)serialisation for MCAP
    'zstandard': 'zstandard',          # zstd chunk compression (circhyd_ros.bag reader)
    'lz4': 'lz4',                      # lz4 chunk compression (circhyd_ros.bag reader)
}


def _package_xml():
    return ET.parse(REPO_ROOT / 'package.xml').getroot()


def _exec_depends(root):
    tags = ('exec_depend', 'depend')
    return {el.text.strip() for tag in tags for el in root.findall(tag)}


def _requirements():
    names = set()
    for line in (REPO_ROOT / 'requirements.txt').read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            names.add(re.split(r'[\[<>=!~; ]', line, maxsplit=1)[0].lower().replace('_', '-'))
    return names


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
    requirements = _requirements()
    stdlib = set(sys.stdlib_module_names) | {'__future__'}
    missing = []
    for module, files in sorted(_imported_top_level_modules().items()):
        if module in stdlib or module == PACKAGE:
            continue
        if module in NO_ROSDEP_KEY:
            if NO_ROSDEP_KEY[module] not in requirements:
                missing.append(f'{module} (requirements.txt: {NO_ROSDEP_KEY[module]}) '
                               f'imported by {files[0]}')
            continue
        key = ROSDEP_KEYS.get(module, module)
        if key not in depends:
            missing.append(f'{module} (exec_depend {key}) imported by {files[0]}')
    assert not missing, 'undeclared dependencies:\n' + '\n'.join(missing)


def test_scanner_sees_core_dependencies():
    # Guards against the scan silently finding nothing (core uses numpy).
    assert 'numpy' in _imported_top_level_modules()
