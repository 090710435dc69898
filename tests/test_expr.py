"""Safe expressions: the whitelist, the size limits, and that scenario text runs no code."""

from __future__ import annotations

import copy
import sys

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from fptfc_mj import cli
from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario import expr
from tests.conftest import PAPER
from tests.scenario_walk import SCHEMA_ROOT, get, is_stringy, path_of, walk

T = np.linspace(0.0, 2.0, 5)


def test_values_against_numpy():
    e = expr.parse("0.5*cos(1.2*t + pi/4*(m - 2))", ("t", "m"), path="p")
    m = np.arange(1.0, 4.0)
    np.testing.assert_allclose(e(t=T[:, None], m=m[None, :]),
                               0.5 * np.cos(1.2 * T[:, None] + np.pi / 4 * (m[None, :] - 2)))
    assert float(expr.parse(3, ("t",), path="p")(t=T).max()) == 3.0
    np.testing.assert_allclose(expr.parse("maximum(t, 1) % 0.7 - -t**2", ("t",), path="p")(t=T),
                               np.maximum(T, 1) % 0.7 + T**2)


@pytest.mark.parametrize("source,message", [
    ("sin + t", "function 'sin' used as a value"),
    ("exp", "function 'exp' used as a value"),
    ("sin(t, t)", "sin takes 1 argument, got 2"),       # a ufunc's 2nd argument is `out`
    ("minimum(t)", "minimum takes 2 arguments, got 1"),
    ("sin()", "sin takes 1 argument, got 0"),
    ("1e400", "too large for a float"),
    ("1" * 400, "too large for a float"),
    ("t" + "+t" * 300, "longer than 500"),
    ("*".join(["(t+t)"] * 80), "more than 200 terms"),
    ("-" * 120 + "t", "nests deeper than 100"),
    ("(" * 240 + "t" + ")" * 240, "cannot parse"),          # the parser's own limit (200)
    ("t\x00", "cannot parse"),
    ("t if t else 1", "IfExp not allowed"),
    ("t > 1", "Compare not allowed"),
    ("t and 1", "BoolOp not allowed"),
    ("t << 1", "operator LShift not allowed"),
    ("~t", "operator Invert not allowed"),
    ("t.real", "Attribute not allowed"),
    ("t[0]", "Subscript not allowed"),
    ("'a'", "only numbers may appear as literals"),
    ("True", "only numbers"),
    ("1j", "only numbers"),
    ("sin(x=t)", "keyword arguments"),
    ("sin(*t)", "Starred not allowed"),
    ("np.sin(t)", "call not allowed"),
    ("m", "unknown name 'm'"),
    ("lambda: 1", "Lambda not allowed"),
    ("[t for t in ()]", "ListComp not allowed"),
    ("(t := 1)", "NamedExpr not allowed"),
    ("t;t", "cannot parse"),
    # look-alikes Python folds to ASCII names (NFKC): they evaluated as t, e, sin
    ("\uff54", "name '\uff54' in '\uff54' is not plain ASCII (Python would read it as 't')"),
    ("\U0001d461 + 1", "not plain ASCII (Python would read it as 't')"),
    ("2*\u212f", "not plain ASCII (Python would read it as 'e')"),
    ("\uff53\uff49\uff4e(t)", "not plain ASCII (Python would read it as 'sin')"),
    ("\ufb01", "not plain ASCII (Python would read it as 'fi')"),   # was "unknown name 'fi'"
])
def test_refused(source, message):
    with pytest.raises(ScenarioError, match=None) as info:
        expr.parse(source, ("t",), path="leader.position[0]")
    assert info.value.path == "leader.position[0]"
    assert message in info.value.message, info.value.message
    assert "\n" not in str(info.value)


def test_overflowing_results_are_inf_not_a_hang():
    e = expr.parse("9**9**9**9", ("t",), path="p")
    assert np.isinf(e(t=T)).all()           # floats: no big-integer arithmetic ever happens


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="tm0123456789.e+-*/%()pisncoqrxabhl_, ", max_size=60))
def test_any_text_parses_or_is_refused_and_never_raises_on_evaluation(source):
    try:
        e = expr.parse(source, ("t", "m"), path="p")
    except ScenarioError as exc:
        assert exc.path == "p" and "\n" not in str(exc)
        return
    out = e(t=T[:, None], m=np.arange(1.0, 3.0)[None, :])
    assert out.dtype == float


INJECTIONS = [
    "__import__('fptfc_sentinel')",
    "__import__('os').system('touch {sentinel}')",
    "open('{sentinel}', 'w').write('x')",
    "exec('import fptfc_sentinel')",
    "eval('__import__(\"fptfc_sentinel\")')",
    "().__class__.__bases__[0].__subclasses__()",
    "sin.__globals__",
    "t if __import__('fptfc_sentinel') else t",
    "[__import__('fptfc_sentinel') for _ in (1,)]",
    "lambda: __import__('fptfc_sentinel')",
    "globals()",
    "$(touch {sentinel})",
    "`touch {sentinel}`",
    "; touch {sentinel}",
    "../../{sentinel}",
    "{{{{ 7*7 }}}}",
    "%(sentinel)s",
    "x\nimport fptfc_sentinel",
]
YAML_TAGS = [
    "!!python/object/apply:os.system ['touch {sentinel}']",
    "!!python/name:fptfc_sentinel.f",
    "!!python/module:fptfc_sentinel",
    "!!python/object/new:fptfc_sentinel.C []",
]


@pytest.fixture
def sentinel(tmp_path, monkeypatch):
    """A module that, if anything imported it, would create a file."""
    mark = tmp_path / "SENTINEL"
    (tmp_path / "fptfc_sentinel.py").write_text(
        f"open({str(mark)!r}, 'w').write('ran')\ndef f():\n    pass\nclass C:\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("fptfc_sentinel", None)
    yield mark
    assert not mark.exists(), "scenario text ran code"
    assert "fptfc_sentinel" not in sys.modules, "scenario text imported a module"


def _dump(data) -> str:
    return yaml.dump(data, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper))


def _string_places(full):
    """Every string-valued place of the scenario (keys and list entries), from the schema."""
    return [leaf.tokens for leaf in walk(SCHEMA_ROOT, full) if is_stringy(leaf.tp)]


def test_injection_into_every_string_key_runs_nothing(every_key, sentinel, tmp_path, capsys):
    full = copy.deepcopy(every_key)
    full["horizon"] = 0.01
    places = _string_places(full)
    names = {path_of(p) for p in places}
    assert {"name", "leader.position[0]", "formation.offset[0]", "physics.integrator",
            "attacks[0].axes[0]", "controller.kind"} <= names
    f = tmp_path / "s.yaml"
    for tokens in places:
        # an expression must be refused; elsewhere a harmless string may pass (the name
        # "sin.__globals__" is a valid folder name), but nothing may run either way
        allowed = (2,) if tokens[0] in ("leader", "formation") else (0, 2)
        for payload in INJECTIONS:
            text = payload.format(sentinel=sentinel)
            data = copy.deepcopy(full)
            get(data, tokens[:-1])[tokens[-1]] = text
            f.write_text(_dump(data))
            assert cli.main(["check", str(f)]) in allowed, (path_of(tokens), payload)
            value = yaml.safe_dump(text, default_style='"').strip()
            rc = cli.main(["check", str(PAPER), "--set", "horizon=0.01", "--set",
                           f"{path_of(tokens)}={value}"])
            assert rc in allowed, (path_of(tokens), payload)
        for tag in YAML_TAGS:
            data = copy.deepcopy(full)
            get(data, tokens[:-1])[tokens[-1]] = "@@TAG@@"
            f.write_text(_dump(data).replace("'@@TAG@@'", tag.format(
                sentinel=sentinel)).replace("@@TAG@@", tag.format(sentinel=sentinel)))
            assert cli.main(["check", str(f)]) == 2, (path_of(tokens), tag)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert not sentinel.exists()


def test_run_with_an_injected_name_writes_nothing(sentinel, tmp_path, capsys, restore_signals):
    out = tmp_path / "out"
    rc = cli.main(["run", str(PAPER), "--out", str(out), "--no-video", "--quiet", "--set",
                   f"name=../../{sentinel.name}"])
    assert rc == 2 and not out.exists() and not sentinel.exists()
    assert "name: expected a string matching" in capsys.readouterr().err


def test_parser_warnings_do_not_reach_the_user(capsys, recwarn):
    with pytest.raises(ScenarioError):
        expr.parse("1if t", ("t",), path="p")        # Python warns "invalid decimal literal"
    assert len(recwarn) == 0
    assert cli.main(["check", str(PAPER), "--set", "leader.position[0]=1if t"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
