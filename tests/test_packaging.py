"""Packaging checks: what a fresh machine and the Docker image rely on."""

import pathlib
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = sorted(p.parent for p in (ROOT / 'ros2_ws' / 'src').glob('*/package.xml'))


def test_dockerfile_passes_hadolint():
    res = subprocess.run(['hadolint', str(ROOT / 'docker' / 'Dockerfile')],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


SHELL_SCRIPTS = (sorted((ROOT / 'scripts').glob('*.sh')) + sorted((ROOT / 'docker').glob('*.sh'))
                 + [ROOT / '.ci' / 'run'])


@pytest.mark.parametrize('script', SHELL_SCRIPTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_shell_scripts_pass_shellcheck(script):
    res = subprocess.run(['shellcheck', '-x', '-s', 'bash', str(script)],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr


@pytest.mark.parametrize('pkg', PACKAGES, ids=lambda p: p.name)
def test_package_xml_is_ament_python_with_valid_maintainer(pkg):
    # An invalid maintainer email makes colcon silently treat the package as plain Python.
    root = ET.parse(pkg / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('export/build_type') == 'ament_python'
    email = root.find('maintainer').get('email')
    assert re.fullmatch(r'[^@\s]+@[^@\s]+\.[a-z]+', email), email


@pytest.mark.parametrize('pkg', PACKAGES, ids=lambda p: p.name)
def test_setup_py_and_package_xml_carry_the_same_version(pkg):
    version = ET.parse(pkg / 'package.xml').getroot().findtext('version')
    setup = (pkg / 'setup.py').read_text()
    assert f"version='{version}'" in setup


def test_installed_executables_are_where_ros2_run_looks():
    lib = ROOT / 'ros2_ws' / 'install' / 'ndsmc' / 'lib' / 'ndsmc'
    for exe in ('plant_sim', 'neural_observer', 'controller', 'recorder', 'replay', 'viewer'):
        assert (lib / exe).is_file(), f'{exe} missing from {lib}'
    marker = ROOT / 'ros2_ws/install/ndsmc/share/ament_index/resource_index/packages/ndsmc'
    assert marker.is_file()


# -- What an installed package needs, declared (ROS 2 packaging) -----------------------

#: Import name -> package.xml key, for every third-party module the packages import.
#: ROS packages (rclpy, std_msgs, ...) are declared under their own names.
PIP_KEYS = {
    'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'control': 'python3-control',
    'yaml': 'python3-yaml', 'rosbags': 'python3-rosbags', 'mcap': 'python3-mcap',
    'mcap_ros2': 'python3-mcap-ros2-support', 'matplotlib': 'python3-matplotlib',
    'ruamel': 'python3-ruamel.yaml', 'distributed': 'python3-distributed',
    'foxglove': 'python3-foxglove-sdk',
}
ROS_MODULES = {'rclpy', 'std_msgs', 'rosgraph_msgs', 'diagnostic_msgs', 'std_srvs',
               'rcl_interfaces', 'lifecycle_msgs', 'builtin_interfaces',
               'ament_index_python'}


def _imports(pkg):
    import ast
    import sys
    names = set()
    for path in (pkg / pkg.name).rglob('*.py'):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(a.name.split('.')[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split('.')[0])
    return {n for n in names if n not in sys.stdlib_module_names and n != pkg.name}


@pytest.mark.parametrize('pkg', PACKAGES, ids=lambda p: p.name)
def test_every_runtime_import_is_declared_in_package_xml(pkg):
    root = ET.parse(pkg / 'package.xml').getroot()
    declared = {e.text for tag in ('exec_depend', 'depend') for e in root.iter(tag)}
    ours = {p.name for p in PACKAGES}
    missing = []
    for mod in sorted(_imports(pkg)):
        if mod in ours or mod in ROS_MODULES:
            key = mod
        elif mod in PIP_KEYS:
            key = PIP_KEYS[mod]
        else:
            missing.append(f'{mod}: not in PIP_KEYS of this test (add its package.xml key)')
            continue
        if key not in declared:
            missing.append(f'{mod}: imported but <exec_depend>{key}</exec_depend> missing')
    assert not missing, f'{pkg.name}/package.xml: ' + '; '.join(missing)


#: Which of our packages each package may import: the floors go one way, ndsmc_core at
#: the bottom, the bag layer (writing and reading bags) on it, the analysis and the
#: nodes on top; only the nodes import ROS.
FLOORS = {'ndsmc_core': set(), 'ndsmc_bag': {'ndsmc_core'},
          'ndsmc_analysis': {'ndsmc_core', 'ndsmc_bag'}, 'ndsmc': {'ndsmc_core', 'ndsmc_bag'}}


@pytest.mark.parametrize('pkg', PACKAGES, ids=lambda p: p.name)
def test_packages_import_only_the_floors_below_them(pkg):
    imported = _imports(pkg)
    ours = imported & {p.name for p in PACKAGES}
    assert ours <= FLOORS[pkg.name], f'{pkg.name} imports {sorted(ours - FLOORS[pkg.name])}'
    if pkg.name != 'ndsmc':
        assert not imported & ROS_MODULES, f'{pkg.name} imports {sorted(imported & ROS_MODULES)}'


@pytest.mark.parametrize('node', ['recorder_node', 'replay_node', 'plant_sim_node',
                                  'observer_node', 'controller_node'])
def test_nodes_do_not_pull_in_the_analysis_or_matplotlib(node):
    # The nodes run on a robot; matplotlib and the analysis belong to the desk.
    code = (f'import sys, ndsmc.{node}; '
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
            "('matplotlib', 'ndsmc_analysis')); "
            'print(bad); sys.exit(1 if bad else 0)')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True)
    assert res.returncode == 0, f'ndsmc.{node} imports {res.stdout.strip()} {res.stderr}'


def test_no_test_helpers_in_the_runtime_packages():
    # synthetic bags and stand-ins live in tests/, not in what gets installed
    for pkg in PACKAGES:
        names = {p.stem for p in (pkg / pkg.name).rglob('*.py')}
        assert not names & {'synth', 'hardware_standin', 'conftest'}, pkg.name


def test_installed_ndsmc_finds_its_parameter_files_in_share():
    from ament_index_python.packages import get_package_share_directory
    share = pathlib.Path(get_package_share_directory('ndsmc')) / 'config'
    files = sorted(p.name for p in (ROOT / 'config').glob('*.yaml'))
    assert files and sorted(p.name for p in share.glob('*.yaml')) == files
    for name in files:
        assert (share / name).read_bytes() == (ROOT / 'config' / name).read_bytes(), name


def test_compose_runs_the_four_nodes_on_one_domain_from_installed_executables():
    import yaml
    doc = yaml.safe_load((ROOT / 'docker' / 'compose.yaml').read_text())
    services = doc['services']
    assert set(services) == {'recorder', 'controller', 'observer', 'plant'}
    lib = ROOT / 'ros2_ws' / 'install' / 'ndsmc' / 'lib' / 'ndsmc'
    domains = set()
    for name, svc in services.items():
        exe = pathlib.Path(svc['command'][0])
        assert exe.parts[:4] == ('ros2_ws', 'install', 'ndsmc', 'lib'), (name, exe)
        assert (lib / exe.name).is_file(), (name, exe)
        for i, arg in enumerate(svc['command']):
            if arg == '--params-file':
                assert (ROOT / svc['command'][i + 1]).is_file(), (name, svc['command'][i + 1])
        domains.add(svc['environment']['ROS_DOMAIN_ID'])
        assert svc['environment']['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert len(domains) == 1, domains


def _git(*args):
    # the image has neither git nor .git: those checks belong to a checkout
    try:
        return subprocess.run(['git', *args], capture_output=True, text=True, cwd=ROOT)
    except FileNotFoundError:
        return subprocess.CompletedProcess(['git'], 128, '', 'git is not installed')


def test_dockerfile_copies_every_tracked_top_level_entry_or_ignores_it():
    # the Dockerfile copies folder by folder (the wheelhouse must stay out of the
    # image); a new top-level folder must be added there or to .dockerignore
    res = _git('ls-files')
    if res.returncode != 0:
        pytest.skip('not a git checkout (e.g. inside the image): ' + res.stderr.strip())
    tracked = {line.split('/')[0] for line in res.stdout.splitlines()}
    copied = set()
    for line in (ROOT / 'docker' / 'Dockerfile').read_text().splitlines():
        if line.startswith('COPY '):
            srcs = [w for w in line.split()[1:-1] if not w.startswith('--')]
            copied |= {w.rstrip('/') for w in srcs}
    ignored = {line.strip().rstrip('/') for line in
               (ROOT / '.dockerignore').read_text().splitlines()
               if line.strip() and not line.startswith(('#', '!'))}
    missing = sorted(tracked - copied - ignored - {'.dockerignore', '.gitignore'})
    assert not missing, f'neither copied by docker/Dockerfile nor in .dockerignore: {missing}'


def test_no_file_refers_to_docs_outside_the_repository():
    # the repository carries its own docs (docs/method.md, docs/metrics.md)
    res = _git('grep', '-n', '-I', '-e', '[.][.]/shared', '-e', '/work/shar[e]d')
    if res.returncode == 128:
        pytest.skip('not a git checkout (e.g. inside the image): ' + res.stderr.strip())
    assert res.returncode == 1 and not res.stdout, res.stdout
