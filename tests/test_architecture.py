"""
The layout's rules, checked on the source tree (no code of ours is run except imports).

- No import cycle between the modules of ``src/`` (every ``import`` counts, also one inside
  a function: a lazy import that dodges a cycle still couples the two modules both ways).
- No module over 600 lines and no function over 80 (a numba kernel, decorated with the
  project's ``jit``, may reach 120 where splitting it would cost speed).
- Each package's core imports with ``rclpy`` and every ``*_msgs`` package absent; only node,
  ROS-runtime and launch modules may need them.
- Each ``package.xml`` declares what its package's modules import.
"""
import ast
from pathlib import Path
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

SRC = Path(__file__).resolve().parents[1] / 'src'
PACKAGES = sorted(p.name for p in SRC.iterdir() if (p / 'package.xml').is_file())
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80
MAX_KERNEL_LINES = 120

# Modules that exist to talk ROS: nodes, command-line front ends that are nodes, the ROS runtime.
ROS_MODULES = re.compile(r'(^|\.)(node|play_cli)$|^driveby_ros\.')

# Import name -> rosdep key for what is not a package of ours.
ROSDEP = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
          'numba': 'python3-numba', 'rosbags': 'python3-rosbags', 'mcap': 'python3-mcap',
          'matplotlib': 'python3-matplotlib', 'dask': 'python3-dask',
          'distributed': 'python3-distributed', 'rclpy': 'rclpy', 'launch': 'launch',
          'launch_ros': 'launch_ros', 'ament_index_python': 'ament_index_python',
          'rcl_interfaces': 'rcl_interfaces', 'builtin_interfaces': 'builtin_interfaces'}


def modules():
    """Yield ``(package, dotted module name, path)`` of every library module in ``src/``."""
    for package in PACKAGES:
        root = SRC / package
        for path in sorted((root / package).rglob('*.py')):
            rel = path.relative_to(root).with_suffix('')
            parts = rel.parts[:-1] if rel.name == '__init__' else rel.parts
            yield package, '.'.join(parts), path


def imported_names(tree, module, is_package):
    """Return every absolute module name imported anywhere in ``tree``."""
    names = set()
    base = module.split('.') if is_package else module.split('.')[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                stem = base[:len(base) - node.level + 1]
                target = '.'.join(stem + ([node.module] if node.module else []))
            else:
                target = node.module
            names.add(target)
            names.update(f'{target}.{alias.name}' for alias in node.names)
    return names


def import_graph():
    """Return ``{module: set of our modules it imports}`` and the set of our modules."""
    table = {name: (path, package) for package, name, path in modules()}
    graph = {}
    for name, (path, _) in table.items():
        tree = ast.parse(path.read_text(), str(path))
        targets = imported_names(tree, name, path.name == '__init__.py')
        graph[name] = {t for t in targets if t in table and t != name}
    return graph, table


def find_cycle(graph):
    """Return one import cycle as a list of modules, or None."""
    state = {}
    stack = []

    def visit(node):
        state[node] = 'open'
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 'open':
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 'done'
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def package_of_module(name):
    """Return the package part of a module's dotted name (its first component)."""
    return name.split('.')[0]


def test_cycle_finder_finds_a_cycle_and_accepts_a_tree():
    assert find_cycle({'a': {'b'}, 'b': {'c'}, 'c': {'a'}}) == ['a', 'b', 'c', 'a']
    assert find_cycle({'a': {'b', 'c'}, 'b': {'c'}, 'c': set()}) is None


def test_no_import_cycle_between_modules():
    graph, _ = import_graph()
    cycle = find_cycle(graph)
    assert cycle is None, 'import cycle: ' + ' -> '.join(cycle)


def test_no_import_cycle_between_packages():
    graph, _ = import_graph()
    packages = {}
    for module, targets in graph.items():
        here = package_of_module(module)
        packages.setdefault(here, set()).update(
            package_of_module(t) for t in targets if package_of_module(t) != here)
    cycle = find_cycle(packages)
    assert cycle is None, 'package import cycle: ' + ' -> '.join(cycle)


def _is_kernel(func):
    for dec in func.decorator_list:
        target = dec.func if isinstance(dec, ast.Call) else dec
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, 'id', '')
        if name in ('jit', '_jit', 'njit'):
            return True
    return False


def test_modules_and_functions_stay_small():
    too_long = []
    for _, name, path in modules():
        text = path.read_text()
        n_lines = text.count('\n')
        if n_lines > MAX_MODULE_LINES:
            too_long.append(f'module {name}: {n_lines} lines > {MAX_MODULE_LINES}')
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                limit = MAX_KERNEL_LINES if _is_kernel(node) else MAX_FUNCTION_LINES
                if length > limit:
                    too_long.append(f'{name}.{node.name}: {length} lines > {limit}')
    assert not too_long, '\n'.join(too_long)


def core_modules():
    """Return the dotted names of the modules that must import without ROS."""
    return [name for _, name, _ in modules() if not ROS_MODULES.search(name)]


def test_core_imports_without_ros():
    blocked = ['rclpy', 'launch', 'launch_ros', 'rcl_interfaces', 'builtin_interfaces',
               'sensor_msgs', 'nav_msgs', 'std_msgs', 'geometry_msgs', 'rosgraph_msgs',
               'diagnostic_msgs', 'visualization_msgs']
    code = '\n'.join([
        'import importlib, sys',
        'class Block:',
        '    def find_spec(self, name, path=None, target=None):',
        f'        if name.split(".")[0] in {blocked!r} or name.split(".")[0].endswith("_msgs"):',
        '            raise ImportError(f"{name} is blocked: core modules must not need ROS")',
        'sys.meta_path.insert(0, Block())',
        'failed = []',
        f'for name in {core_modules()!r}:',
        '    try:',
        '        importlib.import_module(name)',
        '    except ImportError as exc:',
        '        failed.append(f"{name}: {exc}")',
        'print("\\n".join(failed))',
        'sys.exit(1 if failed else 0)',
    ])
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr


def declared_dependencies(package):
    """Return the names a package.xml declares (depend, exec_depend, build_export_depend)."""
    root = ET.parse(SRC / package / 'package.xml').getroot()
    tags = ('depend', 'exec_depend', 'build_export_depend')
    return {el.text.strip() for tag in tags for el in root.iter(tag)}


@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_declares_what_the_package_imports(package):
    declared = declared_dependencies(package)
    stdlib = set(sys.stdlib_module_names)
    missing = set()
    for pkg, name, path in modules():
        if pkg != package:
            continue
        for target in imported_names(ast.parse(path.read_text()), name,
                                     path.name == '__init__.py'):
            top = target.split('.')[0]
            if top in stdlib or top == package or top == '__future__':
                continue
            key = top if top in PACKAGES or top.endswith('_msgs') else ROSDEP.get(top, top)
            if key not in declared:
                missing.add(f'{key} (imported by {name})')
    assert not missing, f'{package}/package.xml does not declare: ' + ', '.join(sorted(missing))
