"""Build the package with colcon in a throw-away workspace and check what it installs."""
import ast
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
PACKAGE = 'circhyd_ros'
PACKAGE_ITEMS = ('package.xml', 'setup.py', 'setup.cfg', 'resource', 'config', 'launch', PACKAGE)
IGNORED = shutil.ignore_patterns('.venv', '.git', '__pycache__', '*.pyc', '*.egg-info',
                                 'build', 'install', 'log')

pytestmark = pytest.mark.slow


def console_scripts(setup_py=REPO_ROOT / 'setup.py'):
    """Return {name: 'module:function'} from the console_scripts list in setup.py."""
    tree = ast.parse(setup_py.read_text(), filename=str(setup_py))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'entry_points':
            entry_points = ast.literal_eval(node.value)
            scripts = {}
            for spec in entry_points.get('console_scripts', []):
                name, target = (part.strip() for part in spec.split('=', 1))
                scripts[name] = target
            return scripts
    raise AssertionError('setup.py declares no entry_points')


def test_console_scripts_parse():
    scripts = console_scripts()
    assert scripts, 'setup.py declares no console_scripts'
    for name, target in scripts.items():
        module, sep, func = target.partition(':')
        assert sep and module.startswith(PACKAGE + '.') and func, (name, target)


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    colcon = Path(sys.executable).parent / 'colcon'
    if not colcon.exists():
        pytest.fail(f'colcon not found next to {sys.executable}: run ./tools/setup.sh')
    ws = tmp_path_factory.mktemp('colcon_ws')
    pkg = ws / 'src' / PACKAGE
    pkg.mkdir(parents=True)
    for item in PACKAGE_ITEMS:
        src = REPO_ROOT / item
        if src.is_dir():
            shutil.copytree(src, pkg / item, ignore=IGNORED)
        elif src.exists():
            shutil.copy2(src, pkg / item)
    env = dict(os.environ)
    env['COLCON_HOME'] = str(ws / '.colcon')  # no user-level colcon defaults
    env['COLCON_EXTENSION_BLOCKLIST'] = 'colcon_core.event_handler.desktop_notification'
    env['PYTHONDONTWRITEBYTECODE'] = '1'
    cmd = [str(colcon), '--log-base', str(ws / 'log'), 'build',
           '--base-paths', str(ws / 'src'),
           '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install'),
           '--event-handlers', 'console_direct-', 'status-', 'summary+',
           '--executor', 'sequential']
    result = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, (
        f'colcon build failed ({result.returncode})\nstdout:\n{result.stdout}\n'
        f'stderr:\n{result.stderr}')
    return ws / 'install' / PACKAGE


def test_console_scripts_installed(colcon_install):
    for name in console_scripts():
        exe = colcon_install / 'lib' / PACKAGE / name
        assert exe.is_file(), f'{exe} missing'
        assert exe.stat().st_mode & stat.S_IXUSR, f'{exe} is not executable'


def test_share_files_installed(colcon_install):
    share = colcon_install / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()
    assert (share / PACKAGE / 'package.xml').is_file()
    config = sorted((REPO_ROOT / 'config').glob('*.yaml')) + sorted((REPO_ROOT / 'config').glob('*.json'))
    assert REPO_ROOT / 'config' / 'foxglove_layout.json' in config
    for source in config + sorted((REPO_ROOT / 'launch').glob('*.launch.py')):
        installed = share / PACKAGE / source.parent.name / source.name
        assert installed.is_file(), f'{installed} missing'
        assert installed.read_bytes() == source.read_bytes()


def test_installed_launch_file_finds_its_installed_parameter_file(colcon_install):
    from test.launch_stub import load_launch_description, resolve

    share = colcon_install / 'share' / PACKAGE
    description = load_launch_description(share / 'launch' / 'hip.launch.py')
    nodes = resolve(description, {'record': 'true'}, {PACKAGE: share})
    files = {f for node in nodes for f in node.parameter_files}
    assert files == {share / 'config' / 'defaults.yaml'} and all(f.is_file() for f in files)


def _site_packages(install):
    found = sorted({p for pattern in ('lib/python*/site-packages', 'lib/python*/dist-packages',
                                      'local/lib/python*/dist-packages')
                    for p in install.glob(pattern)})
    assert found, f'no site-packages under {install}'
    return found


def test_installed_commands_help(colcon_install):
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        [str(p) for p in _site_packages(colcon_install)]
        + ([env['PYTHONPATH']] if env.get('PYTHONPATH') else []))
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(colcon_install)] + ([env['AMENT_PREFIX_PATH']] if env.get('AMENT_PREFIX_PATH')
                                 else []))
    # The installed copy, not the working tree, must be the one that runs.
    where = subprocess.run(
        [sys.executable, '-c', f'import {PACKAGE}; print({PACKAGE}.__file__)'],
        cwd=colcon_install, env=env, capture_output=True, text=True, timeout=60)
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()).resolve().is_relative_to(colcon_install.resolve())

    def run(name, *args):
        exe = colcon_install / 'lib' / PACKAGE / name
        result = subprocess.run([str(exe), *args], cwd=colcon_install, env=env,
                                capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, f'stdout:\n{result.stdout}\nstderr:\n{result.stderr}'
        return result

    assert 'commands:' in run('circhyd', '--help').stdout
    assert 'usage' in run('circhyd', 'run', '--help').stdout.lower()
    old = run('run_experiment', '--help')       # deprecated for one release, still works
    assert 'usage' in old.stdout.lower() and "use 'circhyd run'" in old.stderr
