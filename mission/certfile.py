"""certificate.json, typed: the mission certificate and its parts, written and read here only.

The certify stage (:mod:`fleetsync.mission.certify`) builds a :class:`MissionCertificate`; the
run folder writes :meth:`MissionCertificate.to_document` and a later command reads it back
with :meth:`MissionCertificate.from_document`. Every other module of the mission layer reads
typed attributes: the flat keys of certificate.json (README, "Files a run writes"; a stable
format other tools read) are spelt in this module only.

The document is, in this order: the mission's header (:data:`HEADER_KEYS`), the engines'
record (``paper_*``, ``sdp28_*``, ``full_*``, ``flown_*``: each engine's own flat keys, carried
as they are), the lossy network's coverage (``lossy_*``), the comparison ``table`` (one
:class:`CertificateRow` per source), the verdict (``certified``, ``not_certified_because``),
the tuned gains (``tuned_*``) and the safety chain (:class:`ChainRecord`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias, cast

from fleetsync.mission.jsonvalues import opt_float, req_float

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "FORMAT",
    "HEADER_KEYS",
    "OFFSETS_REASON",
    "TABLE_COLUMNS",
    "CertificateRow",
    "CertifyOutcome",
    "ChainRecord",
    "ChainRound",
    "FlownNetwork",
    "LossyCoverage",
    "MissionCertificate",
    "RowSeparation",
    "TunedGains",
    "display_row",
    "guaranteeing_rows",
]

FORMAT = "fleetsync.certificate/1"

OFFSETS_REASON = (
    "the desired offsets (coordination.offsets) move the vehicles off the plan's simultaneous "
    "schedule, and Remark 6 bounds the separation along that schedule only: no separation is "
    "guaranteed for this mission (fly it with `fleetsync simulate` to see the separation)"
)
"""Why no row guarantees a separation when some desired offset is not zero."""

JSONValue: TypeAlias = object
"""A value as JSON holds it (after :meth:`MissionCertificate.to_document`)."""


def _opt_bool(value: object) -> bool | None:
    if value is None:
        return None
    if not isinstance(value, bool):
        raise TypeError(f"expected true or false, got {value!r}")
    return value


def _opt_str(value: object) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise TypeError(f"expected a string, got {value!r}")
    return value


def _strings(value: object) -> tuple[str, ...]:
    if value is None:
        return ()
    if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
        raise TypeError(f"expected a list of strings, got {value!r}")
    return tuple(value)


@dataclass(frozen=True)
class RowSeparation:
    """Remark 6 on one row's certificate (m); ``guaranteed_m`` <= 0 guarantees nothing."""

    guaranteed_m: float | None
    required_clearance_m: float | None
    timing_loss_m: float | None
    following_loss_m: float | None


@dataclass(frozen=True)
class CertificateRow:
    """One source of (lambda, kappa1, kappa2) and what it gives the mission: a table row.

    Attributes
    ----------
    source : str
        "paper", "SDP (28)", "SDP full" or "flown network".
    valid : bool
        The certificate holds (re-checked).
    rate, kappa1, kappa2 : float or None
        lambda (1/s) and the constants of (22); None for an invalid certificate.
    reason : str
        Why it is not valid (in the mission's terms), or "".
    covers : str
        The class of networks it covers.
    covers_flown : bool
        It covers the network that is flown (only such rows can certify the mission).
    admissible_error : float or None
        Bound (21); None when invalid (or not finite, as read back).
    meets_21 : bool or None
        max(||x_TC(0)||, rho) <= (21); None when unknown (no rho) or invalid.
    binding : str or None
        The term of (21) that is the smallest.
    separation : RowSeparation or None
        Remark 6 with this certificate (None without rho, or with moving offsets).
    admissible_gamma_offset_s, admissible_position_offset_m : float or None
        (21) as an initial gamma offset (s) and along the path at v_d,max (m).
    restore : tuple of str
        When (21) fails: what would restore it (first line: how it fails).
    valid_if : tuple of str
        When invalid: the smallest changes that would make it valid.
    valid_if_note : str or None
        A note to ``valid_if``.
    """

    source: str
    valid: bool
    rate: float | None
    kappa1: float | None
    kappa2: float | None
    reason: str
    covers: str
    covers_flown: bool
    admissible_error: float | None = None
    meets_21: bool | None = None
    binding: str | None = None
    separation: RowSeparation | None = None
    admissible_gamma_offset_s: float | None = None
    admissible_position_offset_m: float | None = None
    restore: tuple[str, ...] = ()
    valid_if: tuple[str, ...] = ()
    valid_if_note: str | None = None

    @property
    def guaranteed_separation_m(self) -> float | None:
        """Remark 6's guaranteed separation with this certificate (m), None if not computed."""
        return None if self.separation is None else self.separation.guaranteed_m

    def to_dict(self) -> dict[str, JSONValue]:
        """The row of certificate.json's ``table`` (keys present as the format has them)."""
        out: dict[str, JSONValue] = {
            "source": self.source,
            "valid": self.valid,
            "lambda": self.rate,
            "kappa1": self.kappa1,
            "kappa2": self.kappa2,
            "reason": self.reason,
            "covers": self.covers,
            "covers_flown": self.covers_flown,
            "admissible_error": self.admissible_error,
            "meets_21": self.meets_21,
            "binding": self.binding,
            "guaranteed_separation_m": self.guaranteed_separation_m,
        }
        if self.valid:
            out["admissible_gamma_offset_s"] = self.admissible_gamma_offset_s
            out["admissible_position_offset_m"] = self.admissible_position_offset_m
        if self.restore:
            out["restore"] = list(self.restore)
        if self.separation is not None:
            out["required_clearance_m"] = self.separation.required_clearance_m
            out["timing_loss_m"] = self.separation.timing_loss_m
            out["following_loss_m"] = self.separation.following_loss_m
        if self.valid_if:
            out["valid_if"] = list(self.valid_if)
        if self.valid_if_note is not None:
            out["valid_if_note"] = self.valid_if_note
        return out

    @classmethod
    def from_dict(cls, row: Mapping[str, JSONValue]) -> CertificateRow:
        """A row as :meth:`to_dict` wrote it. Raises KeyError or TypeError if malformed."""
        separation = None
        if "timing_loss_m" in row:
            separation = RowSeparation(
                opt_float(row.get("guaranteed_separation_m")),
                opt_float(row.get("required_clearance_m")),
                opt_float(row.get("timing_loss_m")),
                opt_float(row.get("following_loss_m")),
            )
        valid = _opt_bool(row["valid"])
        return cls(
            source=str(row["source"]),
            valid=bool(valid),
            rate=opt_float(row.get("lambda")),
            kappa1=opt_float(row.get("kappa1")),
            kappa2=opt_float(row.get("kappa2")),
            reason=_opt_str(row.get("reason")) or "",
            covers=_opt_str(row.get("covers")) or "",
            covers_flown=bool(_opt_bool(row.get("covers_flown", True))),
            admissible_error=opt_float(row.get("admissible_error")),
            meets_21=_opt_bool(row.get("meets_21")),
            binding=_opt_str(row.get("binding")),
            separation=separation,
            admissible_gamma_offset_s=opt_float(row.get("admissible_gamma_offset_s")),
            admissible_position_offset_m=opt_float(row.get("admissible_position_offset_m")),
            restore=_strings(row.get("restore")),
            valid_if=_strings(row.get("valid_if")),
            valid_if_note=_opt_str(row.get("valid_if_note")),
        )


def lossy_guarantee(guaranteed_m: float | None, lossy: LossyCoverage | None) -> float | None:
    """The separation guaranteed a flight on a lossy network: what the table keeps on the
    simulated realisation, and no more than the least over the realisations drawn (None
    where one of them keeps none)."""
    if lossy is None or guaranteed_m is None:
        return guaranteed_m
    if lossy.min_guaranteed_m is None:
        return None
    return min(guaranteed_m, lossy.min_guaranteed_m)


def guaranteeing_rows(table: Sequence[CertificateRow]) -> list[CertificateRow]:
    """The certificate rows whose guaranteed separation holds for the flight (Remark 6).

    A row's bound is Theorem 1's: it holds only for a valid certificate that covers the
    network that is flown and meets (21). A fuzzed auto mission whose (21) failed closed its
    chain on such a row and printed a separation "guaranteed" that nothing proved.
    """
    return [
        r
        for r in table
        if r.valid
        and r.covers_flown
        and r.meets_21 is True
        and r.guaranteed_separation_m is not None
    ]


@dataclass(frozen=True)
class LossyCoverage:
    """How likely a flight's own loss realisation is certified (``lossy_*`` keys).

    Attributes
    ----------
    draws : int
        Realisations tried (0 when none can be certified, so none was drawn).
    valid : int or None
        Of them, with a valid certificate (None when none was drawn).
    certified : int
        Of them, certified under (21) and E.
    probability_lower : float
        One-sided 95 % Clopper-Pearson lower bound on the probability a realisation is.
    min_rate_per_s : float or None
        The smallest certified rate among the valid ones (1/s).
    covers : str
        The sentence that says so.
    min_guaranteed_m : float or None
        The smallest guaranteed separation over the realisations, m (None when one has
        none).
    epsilon, confidence : float
        ``network.loss_scenario``: the draws are N = ceil(ln(1 - confidence) /
        ln(1 - epsilon)).
    """

    draws: int
    valid: int | None
    certified: int
    probability_lower: float
    min_rate_per_s: float | None
    covers: str
    min_guaranteed_m: float | None = None
    epsilon: float = 0.05
    confidence: float = 0.95

    @property
    def all_certified(self) -> bool:
        """Every realisation drawn is certified: the scenario statement holds."""
        return self.draws > 0 and self.certified == self.draws

    @property
    def statement(self) -> str:
        """``with probability >= 95.05 % over loss realisations, at confidence 95 % (59
        independent realisations certified)``, the probability 1 - epsilon met by N."""
        return (
            f"with probability >= {100 * self.probability_lower:.4g} % over loss realisations, "
            f"at confidence {100 * self.confidence:.4g} % ({self.draws} independent "
            "realisations certified)"
        )

    def to_dict(self) -> dict[str, JSONValue]:
        """The ``lossy_*`` keys."""
        return {
            "lossy_draws": self.draws,
            "lossy_valid": self.valid,
            "lossy_certified": self.certified,
            "lossy_probability_lower": self.probability_lower,
            "lossy_min_rate_per_s": self.min_rate_per_s,
            "lossy_covers": self.covers,
            "lossy_min_guaranteed_separation_m": self.min_guaranteed_m,
            "lossy_epsilon": self.epsilon,
            "lossy_confidence": self.confidence,
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, JSONValue]) -> LossyCoverage:
        """From the ``lossy_*`` keys of a document."""
        valid = doc.get("lossy_valid")
        return cls(
            draws=int(req_float(doc["lossy_draws"])),
            valid=None if valid is None else int(req_float(valid)),
            certified=int(req_float(doc["lossy_certified"])),
            probability_lower=req_float(doc["lossy_probability_lower"]),
            min_rate_per_s=opt_float(doc.get("lossy_min_rate_per_s")),
            covers=str(doc["lossy_covers"]),
            min_guaranteed_m=opt_float(doc.get("lossy_min_guaranteed_separation_m")),
            epsilon=req_float(doc.get("lossy_epsilon", 0.05)),
            confidence=req_float(doc.get("lossy_confidence", 0.95)),
        )


@dataclass(frozen=True)
class FlownNetwork:
    """What the report says of the certificate over every flown range network (``flown_*``)."""

    valid: bool
    possible_link_intervals: int | None
    position_error_m: float | None
    small_gain: float | None
    covers: str


@dataclass(frozen=True)
class TunedGains:
    """The gains ``--tune`` found (``tuned_*`` keys), as the notes and tuned.yaml say them."""

    a: float
    b: float
    delta_m_per_s: float
    objective: str
    value: float | None
    own_value: float | None
    full_valid: bool
    evaluated: int
    admissible_error: float | None
    admissible_met: bool | None
    at_edge: str


@dataclass(frozen=True)
class ChainRound:
    """One round of the clearance-margin iteration (:func:`fleetsync.mission.safety.close_chain`).

    Attributes
    ----------
    margin_m : float
        Margin the round planned with: the plan was asked for E + margin, m.
    planned_separation_m : float
        Certified lower bound of the plan's minimum separation, m.
    loss_m : float
        Separation lost to timing and following under the round's certificate, m.
    guaranteed_m : float
        planned - loss, m (negative when the loss exceeds what was planned).
    """

    margin_m: float
    planned_separation_m: float
    loss_m: float
    guaranteed_m: float


@dataclass(frozen=True)
class ChainRecord:
    """The safety chain's keys of certificate.json (flat, SI).

    Attributes
    ----------
    clearance_m : float
        E.
    margin_setting : str or float
        ``planner.clearance_margin`` as given ("auto" or metres).
    margin_m : float
        The margin of the plan that is flown, m.
    planned_clearance_m : float
        E + margin, m.
    guaranteed_separation_m : float or None
        The last round's guaranteed separation, m (None without a round).
    closed : bool
        The guaranteed separation of the flown plan is at least E.
    reason : str or None
        Why the chain did not close.
    rounds : tuple of ChainRound
    """

    clearance_m: float
    margin_setting: str | float
    margin_m: float
    planned_clearance_m: float
    guaranteed_separation_m: float | None
    closed: bool
    reason: str | None
    rounds: tuple[ChainRound, ...]

    def to_dict(self) -> dict[str, JSONValue]:
        """The chain's keys."""
        return {
            "clearance_m": self.clearance_m,
            "clearance_margin_setting": self.margin_setting,
            "clearance_margin_m": self.margin_m,
            "planned_clearance_m": self.planned_clearance_m,
            "guaranteed_separation_m": self.guaranteed_separation_m,
            "chain_closed": self.closed,
            "chain_reason": self.reason,
            "chain_rounds": [
                {
                    "margin_m": r.margin_m,
                    "planned_separation_m": r.planned_separation_m,
                    "loss_m": r.loss_m,
                    "guaranteed_m": r.guaranteed_m,
                }
                for r in self.rounds
            ],
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, JSONValue]) -> ChainRecord:
        """From the chain's keys of a document."""
        setting = doc["clearance_margin_setting"]
        rounds = cast(list[Mapping[str, JSONValue]], doc.get("chain_rounds") or [])
        return cls(
            clearance_m=req_float(doc["clearance_m"]),
            margin_setting=setting if isinstance(setting, str) else req_float(setting),
            margin_m=req_float(doc["clearance_margin_m"]),
            planned_clearance_m=req_float(doc["planned_clearance_m"]),
            guaranteed_separation_m=opt_float(doc.get("guaranteed_separation_m")),
            closed=bool(_opt_bool(doc["chain_closed"])),
            reason=_opt_str(doc.get("chain_reason")),
            rounds=tuple(
                ChainRound(
                    req_float(r["margin_m"]),
                    req_float(r["planned_separation_m"]),
                    req_float(r["loss_m"]),
                    req_float(r["guaranteed_m"]),
                )
                for r in rounds
            ),
        )


#: certificate.json's header: the mission and the schedule it was certified on (SI); each is
#: a field of :class:`MissionCertificate` of the same name, after ``format``
HEADER_KEYS = (
    "mission", "a", "b", "delta", "n_vehicles", "network", "qos_window_s", "qos_mu",
    "qos_mu_t_s", "qos_mu_hat_max", "qos_final_network_held_s", "schedule_intervals",
    "schedule_horizon_s", "schedule_sample_dt_s", "schedule_closure", "covers", "x_tc0_norm",
    "gamma_offset_s", "gamma_offset_position_m", "rho", "rho_source", "rho_statement", "g_alpha",
    "laplacian_norm_max", "planned_separation_m",
)  # fmt: skip
_CHAIN_KEYS = frozenset(ChainRecord(0.0, 0.0, 0.0, 0.0, None, False, None, ()).to_dict())
_VERDICT_KEYS = frozenset(
    ("table", "certified", "not_certified_because", "format", "guaranteed_separation_m")
)


@dataclass(frozen=True)
class MissionCertificate:
    """certificate.json: the coordination certificate of a mission, typed.

    The header fields carry the names of their keys (:data:`HEADER_KEYS`; SI units:
    ``qos_*`` the QoS (17) of the schedule and mu_hat's maximum, ``schedule_*`` the schedule
    certified, ``x_tc0_norm`` ||x_TC(0)||, ``gamma_offset_*`` the mission's initial offset,
    ``rho`` the path-following bound, ``rho_source`` where it came from (a key of
    :data:`fleetsync.mission.safety.RHO_SOURCES`) and ``rho_statement`` what it rests on
    (proved, with a stated probability, or a measurement), ``g_alpha`` the gain of alpha,
    ``planned_separation_m`` the certified separation of the plan).

    Attributes
    ----------
    record : mapping
        The engines' own flat keys (``paper_*``, ``sdp28_*``, ``full_*``, ``flown_*``), in
        the order they were computed; written as they are.
    rows : tuple of CertificateRow
        The comparison table.
    certified : bool
        The verdict (:func:`fleetsync.mission.certify.verdict`).
    not_certified_because : tuple of str
        Why not, and what to change.
    lossy : LossyCoverage or None
        A lossy network's coverage of a flight's own realisation.
    tuned_record : mapping or None
        ``--tune``'s ``tuned_*`` keys (:attr:`tuned` reads them).
    chain : ChainRecord or None
        The safety chain, when the plan came out of it.
    """

    mission: str
    a: float
    b: float
    delta: float
    n_vehicles: int
    network: str
    qos_window_s: float
    qos_mu: float
    qos_mu_t_s: float
    qos_mu_hat_max: float | None
    qos_final_network_held_s: float
    schedule_intervals: int
    schedule_horizon_s: float
    schedule_sample_dt_s: float
    schedule_closure: str
    covers: str
    x_tc0_norm: float
    gamma_offset_s: float
    gamma_offset_position_m: float
    rho: float | None
    rho_source: str | None
    g_alpha: float
    laplacian_norm_max: float
    planned_separation_m: float
    record: Mapping[str, JSONValue]
    rows: tuple[CertificateRow, ...]
    certified: bool
    not_certified_because: tuple[str, ...]
    lossy: LossyCoverage | None = None
    tuned_record: Mapping[str, JSONValue] | None = None
    chain: ChainRecord | None = None
    rho_statement: str | None = None

    # ------------------------------------------------------------ engine facts the notes use
    @property
    def full_valid(self) -> bool:
        """The full-state certificate is valid."""
        return bool(self.record.get("full_valid"))

    @property
    def full_envelope(self) -> str:
        """The full-state certificate's (rate, kappa1) envelope, "" if none."""
        return _opt_str(self.record.get("full_envelope")) or ""

    @property
    def full_floquet_rate_per_s(self) -> float:
        """The Floquet rate, the best any periodic certificate reaches (1/s)."""
        return req_float(self.record.get("full_floquet_rate_per_s"))

    @property
    def flown(self) -> FlownNetwork | None:
        """The certificate over the flown range network, None when none was computed."""
        r = self.record
        if "flown_valid" not in r:
            return None
        links = r.get("flown_possible_link_intervals")
        return FlownNetwork(
            valid=bool(r["flown_valid"]),
            possible_link_intervals=None if links is None else int(req_float(links)),
            position_error_m=opt_float(r.get("flown_position_error_m")),
            small_gain=opt_float(r.get("flown_small_gain")),
            covers=_opt_str(r.get("flown_covers")) or "",
        )

    @property
    def tuned(self) -> TunedGains | None:
        """The tuned gains (``--tune``), None when no search ran."""
        t = self.tuned_record
        if t is None:
            return None
        return TunedGains(
            a=req_float(t["tuned_a"]),
            b=req_float(t["tuned_b"]),
            delta_m_per_s=req_float(t["tuned_delta_m_per_s"]),
            objective=str(t["tuned_objective"]),
            value=opt_float(t.get("tuned_value")),
            own_value=opt_float(t.get("tuned_own_value")),
            full_valid=bool(t.get("tuned_full_valid")),
            evaluated=int(req_float(t.get("tuned_evaluated", 0))),
            admissible_error=opt_float(t.get("tuned_admissible_error")),
            admissible_met=_opt_bool(t.get("tuned_admissible_met")),
            at_edge=_opt_str(t.get("tuned_at_edge")) or "",
        )

    @property
    def guaranteed_separation_m(self) -> float | None:
        """The separation Remark 6 guarantees the flight (m): the chain's last round, else
        the best row that holds for the flight; None when nothing does."""
        if self.chain is not None:
            return self.chain.guaranteed_separation_m
        held = [r.guaranteed_separation_m for r in guaranteeing_rows(self.rows)]
        best = max((g for g in held if g is not None), default=None)
        return lossy_guarantee(best, self.lossy)

    # ------------------------------------------------------------ the document
    def to_document(self) -> dict[str, JSONValue]:
        """certificate.json (flat keys, SI; written by the run folder)."""
        doc: dict[str, JSONValue] = {"format": FORMAT}
        doc.update((key, getattr(self, key)) for key in HEADER_KEYS)
        doc.update(self.record)
        if self.lossy is not None:
            doc.update(self.lossy.to_dict())
        doc["table"] = [r.to_dict() for r in self.rows]
        doc["certified"] = self.certified
        doc["not_certified_because"] = list(self.not_certified_because)
        # what the flight is promised, in one key (the chain's last round, when it ran)
        doc["guaranteed_separation_m"] = self.guaranteed_separation_m
        if self.tuned_record is not None:
            doc.update(self.tuned_record)
        if self.chain is not None:
            doc.update(self.chain.to_dict())
        return doc

    @classmethod
    def from_document(cls, doc: Mapping[str, JSONValue]) -> MissionCertificate:
        """certificate.json as read (:meth:`to_document`'s keys).

        Raises
        ------
        KeyError, TypeError, ValueError
            A key is missing or of the wrong kind (an edited or truncated file).
        """
        own = set(HEADER_KEYS) | _CHAIN_KEYS | _VERDICT_KEYS
        record = {
            k: v for k, v in doc.items() if k not in own and not k.startswith(("lossy_", "tuned_"))
        }
        tuned = {k: v for k, v in doc.items() if k.startswith("tuned_")}
        rows = cast(list[Mapping[str, JSONValue]], doc["table"])
        return cls(
            mission=str(doc["mission"]),
            a=req_float(doc["a"]),
            b=req_float(doc["b"]),
            delta=req_float(doc["delta"]),
            n_vehicles=int(req_float(doc["n_vehicles"])),
            network=str(doc["network"]),
            qos_window_s=req_float(doc["qos_window_s"]),
            qos_mu=req_float(doc["qos_mu"]),
            qos_mu_t_s=req_float(doc["qos_mu_t_s"]),
            qos_mu_hat_max=opt_float(doc["qos_mu_hat_max"]),
            qos_final_network_held_s=req_float(doc["qos_final_network_held_s"]),
            schedule_intervals=int(req_float(doc["schedule_intervals"])),
            schedule_horizon_s=req_float(doc["schedule_horizon_s"]),
            schedule_sample_dt_s=req_float(doc["schedule_sample_dt_s"]),
            schedule_closure=str(doc["schedule_closure"]),
            covers=str(doc["covers"]),
            x_tc0_norm=req_float(doc["x_tc0_norm"]),
            gamma_offset_s=req_float(doc["gamma_offset_s"]),
            gamma_offset_position_m=req_float(doc["gamma_offset_position_m"]),
            rho=opt_float(doc["rho"]),
            rho_source=_opt_str(doc["rho_source"]),
            rho_statement=_opt_str(doc.get("rho_statement")),
            g_alpha=req_float(doc["g_alpha"]),
            laplacian_norm_max=req_float(doc["laplacian_norm_max"]),
            planned_separation_m=req_float(doc["planned_separation_m"]),
            record=record,
            rows=tuple(CertificateRow.from_dict(r) for r in rows),
            certified=bool(_opt_bool(doc["certified"])),
            not_certified_because=_strings(doc.get("not_certified_because")),
            lossy=LossyCoverage.from_dict(doc) if "lossy_draws" in doc else None,
            tuned_record=tuned or None,
            chain=ChainRecord.from_dict(doc) if "chain_closed" in doc else None,
        )


@dataclass(frozen=True)
class CertifyOutcome:
    """The mission certificate and the QoS estimate mu_hat(t) (Fig. 5) along the plan.

    A certificate read back from a run folder has empty ``times`` and ``mu_hat`` (its figure
    is there already).
    """

    certificate: MissionCertificate
    times: np.ndarray
    mu_hat: np.ndarray

    @property
    def document(self) -> dict[str, object]:
        """certificate.json's content (flat keys, SI)."""
        return self.certificate.to_document()

    @property
    def table(self) -> list[dict[str, object]]:
        """The comparison table as certificate.json holds it."""
        return [r.to_dict() for r in self.certificate.rows]


TABLE_COLUMNS = (
    "source", "valid", "lambda [1/s]", "kappa1", "kappa2", "admissible (21)", "offset [s]",
    "meets (21)", "guaranteed sep. [m]",
)  # fmt: skip


def display_row(r: CertificateRow) -> list[str]:
    """One certificate row as the CLI table and report.md show it (:data:`TABLE_COLUMNS`).

    "offset [s]": the initial gamma offset (21) tolerates (every gamma_i(0) - o_i within that
    many seconds of a common value, gamma_dot(0) = 1). "meets (21)" is yes or no whenever the
    answer is known ("? rho" when it needs a path-following bound). A guaranteed separation
    <= 0 m is not a distance, and where (21) fails nothing guarantees one (Theorem 1 needs
    (21) for (6)): both read "none". A row that does not cover the network that is flown (a
    delayed or directed network, the nominal rows of a range network) guarantees nothing of
    the flight: "- (not flown)".
    """
    from fleetsync.mission.summary import format_value as f

    unknown = "? rho" if r.valid else "-"
    meets, sep = r.meets_21, r.guaranteed_separation_m
    offset = r.admissible_gamma_offset_s
    if not r.covers_flown:  # a separation of a network that is not flown guarantees nothing
        sep_text = "- (not flown)" if r.valid else "-"
    else:
        sep_text = (
            unknown if sep is None else (f(sep) if sep > 0 and meets is not False else "none")
        )
    return [
        r.source,
        f(r.valid),
        f(r.rate),
        f(r.kappa1),
        f(r.kappa2),
        f(r.admissible_error),
        "-" if offset is None else f"+-{offset:.3g}",
        unknown if meets is None else f(meets),
        sep_text,
    ]
