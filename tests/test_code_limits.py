"""Size limits of the project's code, checked on the source (benchmarks and tests are not
scanned): no function over 60 lines, no function with more than 8 parameters (self and cls
not counted) unless it is a click command, whose parameters are its options, and no module
over 500 lines. A function that needs more inputs takes a frozen dataclass of them; a module
that grows past the limit splits by reason to change."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.test_layers import PACKAGES, ROOT, all_modules

MAX_FUNCTION_LINES = 60
MAX_PARAMETERS = 8
MAX_MODULE_LINES = 500


def _dotted(node: ast.expr) -> str:
    """`click.option` for the expression click.option (or the call click.option(...))."""
    if isinstance(node, ast.Call):
        return _dotted(node.func)
    if isinstance(node, ast.Attribute):
        return f"{_dotted(node.value)}.{node.attr}"
    return node.id if isinstance(node, ast.Name) else ""


def is_click_command(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    """Decorated as a click command (click.command, click.group, <group>.command) or with a
    click option or argument (click.*, or a shared option decorator such as
    clikit.json_option): its parameters are the command line's options."""
    for deco in fn.decorator_list:
        name = _dotted(deco)
        last = name.rpartition(".")[2]
        if name.startswith("click.") or last in ("command", "group") or last.endswith("_option"):
            return True
    return False


def parameter_count(args: ast.arguments) -> int:
    """Every parameter (positional-only, positional, keyword-only, *args, **kwargs) but a
    leading self or cls."""
    positional = [*args.posonlyargs, *args.args]
    n = len(positional) + len(args.kwonlyargs) + (args.vararg is not None) + \
        (args.kwarg is not None)
    return n - (1 if positional and positional[0].arg in ("self", "cls") else 0)


def offenders(source: str, rel: str) -> list[str]:
    """`file:line what` for each limit the module's source breaks."""
    out = []
    n_lines = len(source.splitlines())
    if n_lines > MAX_MODULE_LINES:
        out.append(f"{rel}:1 module has {n_lines} lines (limit {MAX_MODULE_LINES})")
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        length = node.end_lineno - node.lineno + 1
        if length > MAX_FUNCTION_LINES:
            out.append(f"{rel}:{node.lineno} {node.name}() has {length} lines "
                       f"(limit {MAX_FUNCTION_LINES})")
        n = parameter_count(node.args)
        if n > MAX_PARAMETERS and not is_click_command(node):
            out.append(f"{rel}:{node.lineno} {node.name}() has {n} parameters "
                       f"(limit {MAX_PARAMETERS}; group them in a frozen dataclass)")
    return out


def project_modules(root: Path = ROOT) -> list[Path]:
    return list(all_modules(root).values())


def test_the_scan_finds_the_project():
    files = project_modules()
    assert len(files) > 50 and all(f.suffix == ".py" for f in files)
    assert {f.relative_to(ROOT).parts[0] for f in files} == set(PACKAGES)


def test_no_function_module_or_parameter_list_over_its_limit():
    found = []
    for f in project_modules():
        found += offenders(f.read_text(encoding="utf-8"), str(f.relative_to(ROOT)))
    assert not found, f"{len(found)} over the limits:\n" + "\n".join(found)


def _function(name: str, params: str, body_lines: int, decorators: str = "") -> str:
    body = "".join(f"    x{i} = {i}\n" for i in range(body_lines - 1))
    return f"{decorators}def {name}({params}):\n{body}    return None\n"


def test_the_scan_catches_each_limit_and_spares_click_commands():
    nine = ", ".join(f"p{i}" for i in range(9))
    eight = ", ".join(f"p{i}" for i in range(8))
    source = "\n".join([
        "import click\n",
        _function("long_one", "", 60),                      # def + 60 lines = 61
        _function("just_fits", "", 59),                     # 60 lines
        _function("nine_params", nine, 1),
        _function("star_params", "a, *args, b, **kwargs", 1),
        "class C:\n" + "".join("    " + ln + "\n" for ln in
                               _function("method", f"self, {eight}", 1).splitlines()),
        _function("command", "a, b, c, d, e, f, g, h, i, j", 2,
                  "@click.command()\n@click.option('--a')\n"),
        _function("sub", nine, 2, "@cli.command('sub')\n"),
        _function("shared", nine, 2, "@clikit.json_option\n"),
        _function("long_command", "a", 60, "@click.command()\n"),
    ])
    got = offenders(source, "synthetic.py")
    lines = {g.split()[0]: g for g in got}
    long_at = source.splitlines().index("def long_one():") + 1
    nine_at = source.splitlines().index(f"def nine_params({nine}):") + 1
    long_cmd_at = source.splitlines().index("def long_command(a):") + 1
    assert set(lines) == {f"synthetic.py:{long_at}", f"synthetic.py:{nine_at}",
                          f"synthetic.py:{long_cmd_at}"}, got
    assert "long_one() has 61 lines" in lines[f"synthetic.py:{long_at}"]
    assert "nine_params() has 9 parameters" in lines[f"synthetic.py:{nine_at}"]
    assert "long_command() has 61 lines" in lines[f"synthetic.py:{long_cmd_at}"]
    assert offenders("x = 1\n" * 501, "big.py") == ["big.py:1 module has 501 lines (limit 500)"]
    assert offenders("x = 1\n" * 500, "fits.py") == []
    four = ast.parse("def f(a, *args, b, **kwargs): pass").body[0]
    assert parameter_count(four.args) == 4
