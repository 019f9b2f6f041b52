"""Scenario sources: the instance of every scenario seed.

A source either draws a fresh instance per seed from a paper setting on a network (the paper's
protocol, instance seed = scenario seed), or gives one fixed instance for every seed. Simulation,
evaluation and training all take their instances from here, so a seed means the same instance
everywhere.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from .generate import default_mode, generate_instance, parse_setting
from .instance import Instance, load_instance
from .network import Network, resolve_network


@dataclass(frozen=True)
class Setting:
    """A paper setting: the number of trucks, stops per truck, and every truck's order mode."""

    trucks: int
    stops: int
    mode: str = "sequential"

    @property
    def name(self) -> str:
        """'10T3S'."""
        return f"{self.trucks}T{self.stops}S"

    @staticmethod
    def parse(text: str, mode: str | None = None) -> Setting:
        """'10T3S' → Setting(10, 3); without `mode`, the mode the setting implies (`default_mode`)."""
        trucks, stops = parse_setting(text)
        return Setting(trucks, stops, mode or default_mode(trucks, stops))


class ScenarioSource:
    """Seed → instance on one network: a fresh draw of one of `settings` per seed, or one fixed instance.

    `make(seed, k)` draws setting k; a fixed source returns the same object for every seed, so callers
    can reuse what they built for it. `name` labels the source in results, `fingerprint` says what must
    match when an evaluation resumes into an existing output.
    """

    def __init__(self, network: str, settings: Sequence[Setting],
                 resolved: tuple[Network, str | None] | None = None):
        """Draw `settings` on the network `network` names (synthetic[:SEED] | DIR | FILE); pass
        `resolved` = (network, reference) when it is already loaded."""
        if not settings:
            raise ValueError("give at least one setting")
        self.network_spec: str | None = network
        self.net, self.ref = resolved if resolved is not None else resolve_network(network)
        self.settings = list(settings)
        self.instance: Instance | None = None
        self.name = "+".join(s.name for s in self.settings)
        modes = ", ".join(f"{s.name} {s.mode}" for s in self.settings)
        self.fingerprint = f"setting {modes} on {self.ref}"

    @classmethod
    def fixed(cls, instance: Instance, name: str | None = None, fingerprint: str | None = None) -> ScenarioSource:
        """One instance for every seed; its setting is read from the instance."""
        source = cls.__new__(cls)
        source.network_spec = None
        source.net, source.ref = instance.network, instance.network_path
        mode = instance.trucks[0].order if instance.trucks else "sequential"
        source.settings = [Setting(len(instance.trucks), instance.max_stops, mode)]
        source.instance = instance
        source.name = instance.name if name is None else name
        source.fingerprint = f"instance {source.name}" if fingerprint is None else fingerprint
        return source

    @classmethod
    def from_file(cls, path: str) -> ScenarioSource:
        """The instance file at `path` for every seed, named by the path as given."""
        return cls.fixed(load_instance(path), name=path, fingerprint=f"file {Path(path).resolve()}")

    def make(self, seed: int, k: int = 0) -> Instance:
        """The instance of scenario `seed` (drawn from setting k, or the fixed instance)."""
        if self.instance is not None:
            return self.instance
        s = self.settings[k]
        return generate_instance(self.net, s.trucks, s.stops, s.mode, seed, network_path=self.ref)

    @property
    def network_name(self) -> str:
        """A short name of the network for model cards ('synthetic:0', 'california')."""
        return network_name(self.ref)


def network_name(ref: str | None) -> str:
    """'synthetic:0' stays; a directory or file becomes its base name ('california')."""
    if not ref:
        return "embedded"
    if ref.startswith("synthetic"):
        return ref if ":" in ref else "synthetic:0"
    if Path(ref).name == "synthetic_network.json":  # the shipped file is synthetic_network(0) saved
        return "synthetic:0"
    return Path(ref).stem.lower()
