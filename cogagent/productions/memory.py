"""Procedural memory: every production, indexed by task family, persisted as a folder.

Layout of a rules folder:
    rules/<name>.rule     one rule in the rule language per file (hand-written files may
                          hold several)
    python/<file>.py      rules written by people as Python Production classes: code, run
                          on load only when the user asks (`--allow-python`, or the
                          folder listed in the user's own ALLOW_PYTHON_FILE, never in
                          the folder); the learner never writes these
    utilities.json        name -> {"utility": U, "count": N, "provenance": {...}}
Writes are atomic, so an interrupted run leaves the last complete state.
"""

from __future__ import annotations

import importlib.util
import inspect
import os
import re
from collections.abc import Iterable
from pathlib import Path

from ..atomic import write_json, write_text
from ..knowledge.world import WorldKnowledge
from ..sim.families import FamilyPattern, family_regex
from ..userfile import UserFileError, finite, read_json, read_text, shown
from .base import DONE, Production, Situation
from .rule_lang import RuleError, RuleProduction, compile_rules


class ProceduralMemory:
    def __init__(self, productions: Iterable[Production] = ()):
        self.productions: dict[str, Production] = {}
        self._families: dict[str, tuple[FamilyPattern, list[Production]]] = {}
        self.path: Path | None = None
        self.skipped_python: list[Path] = []
        """Python rule files a load with python="skip" did not run."""
        for p in productions:
            self.add(p)

    def __len__(self) -> int:
        return len(self.productions)

    def __iter__(self):
        return iter(self.productions.values())

    def add(self, p: Production) -> None:
        if p.name in self.productions:
            raise ValueError(f"a rule named {p.name!r} already exists")
        self.productions[p.name] = p
        self._families.setdefault(p.family, (family_regex(p.family), []))[1].append(p)

    def remove(self, name: str) -> Production:
        p = self.productions.pop(name)
        self._families[p.family][1].remove(p)
        if not self._families[p.family][1]:
            del self._families[p.family]
        if self.path is not None:
            (self.path / "rules" / f"{name}.rule").unlink(missing_ok=True)
            self.save_utilities()
        return p

    def families(self) -> list[str]:
        return sorted(self._families)

    def candidates(self, task: str) -> list[Production]:
        """Productions whose family pattern matches the task (an index, so matching
        1,000 rules costs one regex per family, not one per rule)."""
        t = task.strip()
        out: list[Production] = []
        for regex, prods in self._families.values():
            if regex.fullmatch(t):
                out.extend(prods)
        return out

    def applicable(self, situation: Situation) -> list[tuple[Production, str]]:
        """(production, action) for every production whose precondition holds."""
        out = []
        for p in sorted(self.candidates(situation.task), key=lambda p: p.name):
            if p.holds(situation):
                out.append((p, p.apply()))
        return out

    def achieved(self, task: str, situation: Situation) -> bool:
        """Whether one of the goal rules of `task`'s family (a `done` rule whose provenance
        source is "goal") holds for `task` in `situation`'s knowledge: attending to it as a
        subtask would end it at once."""
        goals = [p for p in self.candidates(task)
                 if p.provenance.get("source") == "goal" and p.apply() == DONE]
        if not goals:
            return False
        there = Situation(task, situation.env, situation.world, situation.previous_tasks)
        return any(p.holds(there) for p in goals)

    def unique_name(self, base: str) -> str:
        base = re.sub(r"[^a-z0-9_]+", "_", base.lower()).strip("_")[:56] or "rule"
        if not base[0].isalpha():
            base = "r_" + base
        name, i = base, 2
        while name in self.productions:
            name, i = f"{base}_{i}", i + 1
        return name

    # ---------------------------------------------------------- persistence
    def save(self, path: str | Path | None = None) -> None:
        if path is not None:
            self.path = Path(path)
        if self.path is None:
            raise ValueError("no folder to save the rules in")
        names = set()
        for p in self.productions.values():
            if isinstance(p, RuleProduction):
                write_text(self.path / "rules" / f"{p.name}.rule", p.source_text())
                names.add(p.name)
        for f in (self.path / "rules").glob("*.rule"):
            if f.stem not in names:  # a multi-rule file, now split one rule per file
                f.unlink()
        self.save_utilities()

    def save_rule(self, p: Production) -> None:
        """Persist one new rule and the utilities (used after every learning step)."""
        if self.path is None:
            return
        if isinstance(p, RuleProduction):
            write_text(self.path / "rules" / f"{p.name}.rule", p.source_text())
        self.save_utilities()

    def save_utilities(self) -> None:
        if self.path is None:
            return
        write_json(self.path / "utilities.json", {
            p.name: {"utility": p.utility, "count": p.count, "provenance": p.provenance,
                     "family": p.family}
            for p in self.productions.values()
        })

    @classmethod
    def load(cls, path: str | Path, python: str = "refuse") -> ProceduralMemory:
        """The rules of a rules folder. A RulesFolderError names the file and the problem.

        `python` says what to do with Python rule files (`python/*.py`), which are code:
        "refuse" them (an error saying how to opt in) unless the user trusts this folder
        (`python_trusted`), "skip" them (listed in `skipped_python`; for commands that
        only show rules), or "run" them (the user asked with --allow-python)."""
        if python not in PYTHON_CHOICES:
            raise ValueError(f"python must be one of {PYTHON_CHOICES}, got {python!r}")
        root = Path(path)
        if not root.is_dir():
            raise FileNotFoundError(f"{root}: no such rules folder")
        mem = cls()
        if (root / "rules").exists() and not (root / "rules").is_dir():
            raise RulesFolderError(f"{root / 'rules'}: must be a folder of .rule files")
        rule_dir = own_file(root, root / "rules") if (root / "rules").is_dir() else root
        for f in sorted(rule_dir.glob("*.rule")):
            for p in compile_rules(read_text(own_file(root, f), "rule file"), str(f)):
                p.provenance = {"source": "rule", "file": str(f.relative_to(root))}
                _add(mem, p, f)
        py_files = [own_file(root, f) for f in sorted((root / "python").glob("*.py"))] \
            if (root / "python").is_dir() else []
        if py_files and python == "refuse":
            if not python_trusted(root):
                raise RulesFolderError(
                    f"{root / 'python'} holds Python rules "
                    f"({', '.join(f.name for f in py_files)}), code that runs when loaded; "
                    f"run it only if you trust this folder, by passing --allow-python "
                    f"(cogagent run, cogagent eval) or by adding the line "
                    f"{str(root.resolve())!r} to "
                    f"{allow_python_file() or '~/.config/' + ALLOW_PYTHON_FILE}")
            python = "run"
        if python == "run":
            for f in py_files:
                for p in load_python_rules(f):
                    _add(mem, p, f)
        else:
            mem.skipped_python = py_files
        meta_file = own_file(root, root / "utilities.json")
        if meta_file.exists():
            _apply_utilities(mem, meta_file)
        mem.path = root
        return mem


PYTHON_CHOICES = ("refuse", "skip", "run")

ALLOW_PYTHON_FILE = "cogagent/allow-python"
"""Under the user's config folder ($XDG_CONFIG_HOME, else ~/.config): the rules folders
whose Python rules the user trusts, one absolute path a line (a line starting with `#`
is a comment). The opt-in lives with the user, never in a rules folder: a downloaded
folder cannot opt itself in."""


def allow_python_file() -> Path | None:
    """The user's allow-python file; None where the user has no home folder."""
    try:
        base = os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config"
    except (KeyError, RuntimeError):
        return None
    return Path(base) / ALLOW_PYTHON_FILE


def python_trusted(root: Path) -> bool:
    """Whether the user's allow-python file lists the folder `root` (the same folder
    after symbolic links are resolved; not a folder inside or around it)."""
    f = allow_python_file()
    if f is None or not f.exists():
        return False
    target = root.resolve()
    for n, line in enumerate(read_text(f, "allow-python file").splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        listed = Path(line).expanduser()
        if not listed.is_absolute():
            raise UserFileError(f"{f}: line {n}: {line!r} must be an absolute path of a "
                                "rules folder")
        if listed.resolve() == target:
            return True
    return False


class RulesFolderError(UserFileError):
    """A rules folder cannot be read as one; the message names the file and the problem."""


def own_file(root: Path, f: Path) -> Path:
    """`f`, a file (or folder) of the rules folder `root`, unless a symbolic link takes it
    out of the folder: a downloaded folder's `rules/x.rule -> /etc/passwd` would be read,
    and its first line quoted in the error."""
    if not Path(os.path.realpath(f)).is_relative_to(os.path.realpath(root)):
        raise RulesFolderError(f"{f}: a symbolic link out of the rules folder {root}; a "
                               "rules folder's files must be its own")
    return f


def _add(mem: ProceduralMemory, p: Production, f: Path) -> None:
    if p.name in mem.productions:
        raise RulesFolderError(f"{f}: a second rule named {p.name!r} (names are unique "
                               f"in a rules folder)")
    try:
        mem.add(p)
    except ValueError as e:  # a Python rule's family, checked by family_regex
        raise RulesFolderError(f"{f}: rule {p.name}: {e}") from None


MAX_COUNT = 2 ** 53
"""The largest count of a rule's rewards: a float holds every count up to it exactly (a
4,000-digit count would overflow the utility's update)."""


def _apply_utilities(mem: ProceduralMemory, meta_file: Path) -> None:
    """utilities.json: name -> {"utility": finite number, "count": int >= 0, ...}."""
    meta = read_json(meta_file, "utilities file")
    if not isinstance(meta, dict):
        raise RulesFolderError(f"{meta_file}: must be a JSON object of rule name -> "
                               '{"utility": U, "count": N}')
    for name, m in meta.items():
        if name not in mem.productions:
            continue
        where = f"{meta_file}: {name!r}"
        if not isinstance(m, dict):
            raise RulesFolderError(f"{where}: must be an object "
                                   '{"utility": U, "count": N}, got ' + shown(m))
        p = mem.productions[name]
        u, n = m.get("utility", p.utility), m.get("count", 0)
        if finite(u) is None:
            raise RulesFolderError(f"{where}: utility must be a finite number, got {shown(u)}")
        if isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_COUNT:
            raise RulesFolderError(f"{where}: count must be a whole number from 0 to "
                                   f"{MAX_COUNT:,}, got {shown(n)}")
        prov = m.get("provenance", p.provenance)
        if not isinstance(prov, dict):
            raise RulesFolderError(f"{where}: provenance must be an object")
        p.utility, p.count, p.provenance = float(u), n, dict(prov)


def load_python_rules(path: Path) -> list[Production]:
    """Instantiate every Production subclass defined in a person's Python file."""
    spec = importlib.util.spec_from_file_location(f"cogagent_user_rules_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise RuleError("", 1, "cannot import this Python rule file", str(path))
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as e:  # the user's own code; its error, said in one line
        raise RulesFolderError(f"{path}: failed on load: {type(e).__name__}: {e}") from None
    out = []
    for _, cls in inspect.getmembers(module, inspect.isclass):
        if issubclass(cls, Production) and cls.__module__ == module.__name__:
            p = cls()
            if not p.name or not p.family:
                raise RuleError(cls.__name__, 1, "a Python rule needs `name` and `family`",
                                str(path))
            p.provenance = {"source": "python", "file": str(path)}
            out.append(p)
    return out


DEFAULT_RULESET = "handwritten"
"""The rule set `cogagent run` uses without --rules: the hand-written reference, until a
bootstrap with the model deciding reaches 90% of the testing kitchen (the shipped
`lookahead` set was taught by a search that sees the kitchen's hidden state, so it is not
the default; its README)."""


def ruleset_path(name_or_path: str | Path | None) -> Path:
    """A rule set shipped with the package, by name, or any rules folder by path."""
    if name_or_path is not None and not str(name_or_path).strip():
        raise FileNotFoundError("an empty rules folder name; give a folder or one of the "
                                f"shipped sets: {', '.join(sorted(_shipped()))}")
    name = str(name_or_path or DEFAULT_RULESET)
    p = Path(name)
    if p.is_dir():
        return p
    shipped = _shipped()
    if name in shipped:
        return shipped[name]
    raise FileNotFoundError(f"no rules folder {name!r}; shipped rule sets: "
                            f"{', '.join(sorted(shipped))}")


def _shipped() -> dict[str, Path]:
    """The rule sets shipped with the package, by name."""
    from importlib import resources

    root = resources.files("cogagent.rulesets")
    return {Path(str(d)).name: Path(str(d)) for d in root.iterdir() if d.is_dir()
            and not Path(str(d)).name.startswith("_")}


def load_end_conditions(rules_dir: Path) -> dict[str, str]:
    """A rules folder's end_conditions.json: task family -> when it is achieved."""
    f = own_file(rules_dir, rules_dir / "end_conditions.json")
    ends = read_json(f, "end conditions file") if f.exists() else {}
    if not isinstance(ends, dict) or not all(isinstance(v, str) for v in ends.values()):
        raise UserFileError(f"{f}: end conditions must be a JSON object of task family -> "
                            "text")
    return ends


def load_ruleset(rules: str | Path | None, python: str = "refuse"
                 ) -> tuple[ProceduralMemory, WorldKnowledge, dict[str, str]]:
    """A rules folder (or shipped set) opened read-only: test time writes nothing. A
    folder with no rule is an error: it would only end every episode with no_rule.
    `python`: what to do with its Python rule files (ProceduralMemory.load)."""
    path = ruleset_path(rules)
    memory = ProceduralMemory.load(path, python=python)
    if not len(memory) and not memory.skipped_python:
        raise RulesFolderError(f"{path}: no rule in this rules folder (rules/*.rule)")
    memory.path = None
    wk_file = own_file(path, path / "world_knowledge.json")
    world = WorldKnowledge.load(wk_file) if wk_file.exists() else WorldKnowledge()
    world.path = None
    return memory, world, load_end_conditions(path)
