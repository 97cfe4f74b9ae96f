"""circhyd_ros.core must import without ROS and without the ros/cli/bag layers."""
import ast
import json
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
CORE = REPO_ROOT / 'circhyd_ros' / 'core'
FORBIDDEN_LAYERS = ('circhyd_ros.ros', 'circhyd_ros.cli', 'circhyd_ros.bag')
ROS_EXACT = {'rclpy', 'rcl', 'rmw', 'rcutils', 'rcl_interfaces', 'builtin_interfaces',
             'rosgraph_msgs', 'ament_index_python', 'launch', 'launch_ros', 'rosbag2_py',
             'rpyutils'}
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces', '_actions')
ROS_PREFIXES = ('rosidl_', 'rclpy', 'rmw_', 'rcl_')


def _is_ros(top):
    return top in ROS_EXACT or top.endswith(ROS_SUFFIXES) or top.startswith(ROS_PREFIXES)


BLOCKER = r'''
import importlib.abc, json, pkgutil, sys
repo, exact, suffixes, prefixes, layers = json.loads(sys.argv[1])
sys.path.insert(0, repo)
suffixes, prefixes, layers = tuple(suffixes), tuple(prefixes), tuple(layers)

class Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split('.')[0]
        if (top in exact or top.endswith(suffixes) or top.startswith(prefixes)
                or any(name == l or name.startswith(l + '.') for l in layers)):
            raise ImportError(f'{name} is blocked: circhyd_ros.core must not need it')
        return None

sys.meta_path.insert(0, Blocker())
import circhyd_ros.core
names = [m.name for m in pkgutil.walk_packages(circhyd_ros.core.__path__, 'circhyd_ros.core.')]
for name in names:
    __import__(name)
leaked = sorted(m for m in sys.modules if m.split('.')[0] in exact or m.startswith(layers))
print(json.dumps({'imported': names, 'leaked': leaked}))
'''


def _core_files():
    files = sorted(CORE.rglob('*.py'))
    assert files, f'no modules under {CORE}'
    return files


def test_core_imports_without_ros():
    args = json.dumps([str(REPO_ROOT), sorted(ROS_EXACT), ROS_SUFFIXES, ROS_PREFIXES,
                       FORBIDDEN_LAYERS])
    result = subprocess.run([sys.executable, '-c', BLOCKER, args], cwd=REPO_ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, f'stdout:\n{result.stdout}\nstderr:\n{result.stderr}'
    report = json.loads(result.stdout.strip().splitlines()[-1])
    expected = {'circhyd_ros.core.' + '.'.join(p.relative_to(CORE).with_suffix('').parts)
                for p in _core_files() if p.name != '__init__.py'}
    assert expected <= set(report['imported'])
    assert report['leaked'] == []


def _resolve(package_parts, level, module):
    """Absolute name of `from <level dots><module> import ...` inside package_parts."""
    if not level:
        return module
    base = package_parts[:len(package_parts) - (level - 1)]
    return '.'.join(base + ([module] if module else []))


def _absolute_imports(path):
    """Yield (lineno, absolute module name) for every import in a core module."""
    package_parts = ['circhyd_ros', 'core'] + list(path.relative_to(CORE).parent.parts)
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            module = _resolve(package_parts, node.level, node.module)
            yield node.lineno, module
            for alias in node.names:  # `from circhyd_ros import ros` names a module too
                yield node.lineno, f'{module}.{alias.name}'


def test_core_source_has_no_forbidden_imports():
    offences = []
    for path in _core_files():
        for lineno, module in _absolute_imports(path):
            top = module.split('.')[0]
            if _is_ros(top) or any(module == layer or module.startswith(layer + '.')
                                   for layer in FORBIDDEN_LAYERS):
                offences.append(f'{path.relative_to(REPO_ROOT)}:{lineno}: {module}')
    assert not offences, 'core imports ROS or upper layers:\n' + '\n'.join(offences)


def test_relative_import_resolution():
    core = ['circhyd_ros', 'core']
    assert _resolve(core, 1, 'params') == 'circhyd_ros.core.params'
    assert _resolve(core, 2, 'ros') == 'circhyd_ros.ros'
    assert _resolve(core, 2, None) == 'circhyd_ros'
    assert _resolve(core, 0, 'numpy') == 'numpy'
