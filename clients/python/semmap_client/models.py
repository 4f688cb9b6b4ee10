"""Plain, typed results of the semmap API.

The wrapper converts every protobuf message into one of these frozen
dataclasses so callers get attribute completion, real ``None`` for absent
values, Python enums instead of bare ints, and values that compare and hash
by content (handy in tests and for caching). The generated messages are still
reachable through ``semmap_client.pb`` for anything not wrapped here.
"""

from __future__ import annotations

import enum
import json
from dataclasses import dataclass, field, fields
from typing import Any

from .pb import ontology_pb2, query_pb2, session_pb2, types_pb2


def pb_enum(value: int) -> Any:
    """An IntEnum member as a protobuf enum field value.

    The generated .pyi types enum fields as the protobuf wrapper class, which
    a plain int cannot satisfy statically though it is what protobuf takes.
    """
    return int(value)


class RelationKind(enum.IntEnum):
    """What the first class is to the second (semmap.v1.RelationKind)."""

    UNSPECIFIED = types_pb2.RELATION_KIND_UNSPECIFIED
    SAME = types_pb2.RELATION_KIND_SAME
    PARENT = types_pb2.RELATION_KIND_PARENT
    CHILD = types_pb2.RELATION_KIND_CHILD
    SIBLING = types_pb2.RELATION_KIND_SIBLING
    ANCESTOR = types_pb2.RELATION_KIND_ANCESTOR
    DESCENDANT = types_pb2.RELATION_KIND_DESCENDANT
    UNRELATED = types_pb2.RELATION_KIND_UNRELATED


class MapFormat(enum.IntEnum):
    """Export formats of maps (semmap.v1.MapFormat)."""

    TURTLE = session_pb2.MAP_FORMAT_TURTLE
    JSON_LD = session_pb2.MAP_FORMAT_JSON_LD
    GEOJSON = session_pb2.MAP_FORMAT_GEOJSON


class RdfFormat(enum.IntEnum):
    """Serialisations accepted for ontologies (semmap.v1.RdfFormat)."""

    UNSPECIFIED = ontology_pb2.RDF_FORMAT_UNSPECIFIED
    TURTLE = ontology_pb2.RDF_FORMAT_TURTLE
    RDF_XML = ontology_pb2.RDF_FORMAT_RDF_XML
    N_TRIPLES = ontology_pb2.RDF_FORMAT_N_TRIPLES
    JSON_LD = ontology_pb2.RDF_FORMAT_JSON_LD
    N_QUADS = ontology_pb2.RDF_FORMAT_N_QUADS
    TRIG = ontology_pb2.RDF_FORMAT_TRIG


class Reasoning(enum.IntEnum):
    """What loading materialises of the entailed class structure (semmap.v1.Reasoning)."""

    UNSPECIFIED = ontology_pb2.REASONING_UNSPECIFIED
    NONE = ontology_pb2.REASONING_NONE
    RDFS = ontology_pb2.REASONING_RDFS
    OWL_RL = ontology_pb2.REASONING_OWL_RL


class ResultFormat(enum.IntEnum):
    """Serialisations of SPARQL results (semmap.v1.ResultFormat)."""

    UNSPECIFIED = query_pb2.RESULT_FORMAT_UNSPECIFIED
    JSON = query_pb2.RESULT_FORMAT_JSON
    XML = query_pb2.RESULT_FORMAT_XML
    CSV = query_pb2.RESULT_FORMAT_CSV
    TSV = query_pb2.RESULT_FORMAT_TSV
    TURTLE = query_pb2.RESULT_FORMAT_TURTLE
    N_TRIPLES = query_pb2.RESULT_FORMAT_N_TRIPLES
    JSON_LD = query_pb2.RESULT_FORMAT_JSON_LD


class DecisionRule(enum.IntEnum):
    """When a step adds a new place (semmap.v1.DecisionRule)."""

    UNSPECIFIED = session_pb2.DECISION_RULE_UNSPECIFIED
    BEST_PLACE = session_pb2.DECISION_RULE_BEST_PLACE
    EXISTING_MASS = session_pb2.DECISION_RULE_EXISTING_MASS


class LikelihoodModel(enum.IntEnum):
    """Observation likelihood model (semmap.v1.LikelihoodModel)."""

    UNSPECIFIED = session_pb2.LIKELIHOOD_MODEL_UNSPECIFIED
    PAPER = session_pb2.LIKELIHOOD_MODEL_PAPER
    HOP_DECAY = session_pb2.LIKELIHOOD_MODEL_HOP_DECAY


@dataclass(frozen=True)
class Leg:
    """One straight leg walked: heading (rad, counter-clockwise from east) and metres.

    ``heading_sd_rad`` and ``distance_sd_m`` are the accuracy the odometry
    claims for the leg, when it knows: the standard deviation of the heading
    error this leg adds (heading drift is a random walk; in [0, pi]) and of
    the leg's length (metres, >= 0). A step that reports them gets a motion
    spread from them instead of the session's fixed slope; None leaves the
    session's priors (``EngineParams.heading_drift_sd_rad``,
    ``EngineParams.length_sd``).
    """

    heading_rad: float
    distance_m: float
    heading_sd_rad: float | None = None
    distance_sd_m: float | None = None


@dataclass(frozen=True)
class GeoOrigin:
    """Where a session's map frame lies on the Earth (WGS 84).

    ``latitude_deg``/``longitude_deg`` place the map origin (the session's
    first place); ``y_axis_bearing_deg`` is the compass bearing of the map's
    +y axis, degrees clockwise from true north in [0, 360): 0 when the
    odometry's frame is x east, y north. A georeferenced session exports
    GeoJSON in WGS 84 and gives each place a GeoSPARQL ``geo:asWKT`` point.
    """

    latitude_deg: float
    longitude_deg: float
    altitude_m: float = 0.0
    y_axis_bearing_deg: float = 0.0

    def to_pb(self) -> types_pb2.GeoOrigin:
        return types_pb2.GeoOrigin(
            latitude_deg=self.latitude_deg,
            longitude_deg=self.longitude_deg,
            altitude_m=self.altitude_m,
            y_axis_bearing_deg=self.y_axis_bearing_deg,
        )

    @classmethod
    def from_pb(cls, m: types_pb2.GeoOrigin) -> GeoOrigin:
        return cls(m.latitude_deg, m.longitude_deg, m.altitude_m, m.y_axis_bearing_deg)


@dataclass(frozen=True)
class Point:
    """A position in a session's local map frame, metres (x east, y north)."""

    x_m: float
    y_m: float

    @classmethod
    def from_pb(cls, m: types_pb2.Point) -> Point:
        return cls(m.x_m, m.y_m)


@dataclass(frozen=True)
class OntologyClass:
    """A class of an ontology: canonical IRI and display label."""

    iri: str
    label: str

    @classmethod
    def from_pb(cls, m: types_pb2.OntologyClass) -> OntologyClass:
        return cls(m.iri, m.label)


class ResolvedClasses(list[OntologyClass]):
    """What ResolveLabel found: the classes, best first, as a list.

    ``ambiguous`` is how many of the first ones the word names equally when
    no preferred namespace of the ontology decides between them (0 when it
    is not ambiguous): Relate, Likelihood and Localize refuse such a word.
    """

    def __init__(self, classes: list[OntologyClass], ambiguous: int = 0) -> None:
        super().__init__(classes)
        self.ambiguous = ambiguous

    @classmethod
    def from_pb(cls, m: ontology_pb2.ResolveLabelResponse) -> ResolvedClasses:
        return cls([OntologyClass.from_pb(c) for c in m.classes], m.ambiguous)


@dataclass(frozen=True)
class Relation:
    """A relation between two classes with its subclass hop count."""

    kind: RelationKind
    hops: int

    @classmethod
    def from_pb(cls, m: types_pb2.Relation) -> Relation:
        return cls(RelationKind(m.kind), m.hops)


@dataclass(frozen=True)
class EngineParams:
    """Engine parameters for a new session; ``None`` keeps the server's default.

    One attribute per field of ``semmap.v1.EngineParams``, with the proto's
    names and in its field order; ``tests/test_models.py`` checks that against
    the generated descriptor, so a field added to the proto and not here fails
    the tests. The server validates every value and answers INVALID_ARGUMENT
    naming the field when one is out of range; the ranges below are the
    server's.
    """

    semantic: bool | None = None
    """Use the ontology's likelihoods (True) or the non-semantic baseline (False); default True."""
    sigma0_m: float | None = None
    """Base spread of the motion model, metres, in [0.001, 1e6]; default 3."""
    sigma_per_m: float | None = None
    """Growth of the motion spread per metre walked, in [0, 10]; default 0.1."""
    gate_sigmas: float | None = None
    """Gate of the truncated Gaussian motion model, in sigmas, in (0, 10]; default 3."""
    threshold: float | None = None
    """Decision threshold tau in (0, 1), and below 1/(1 + new-place weight); default 0.5."""
    rule: DecisionRule = DecisionRule.UNSPECIFIED
    """Decision rule; UNSPECIFIED is the server's default, BEST_PLACE."""
    likelihood_model: LikelihoodModel = LikelihoodModel.UNSPECIFIED
    """Observation likelihood model; UNSPECIFIED is the server's default, PAPER."""
    same: float | None = None
    """Likelihood of the same class, in (0, 1]; default 1."""
    parent_child: float | None = None
    """Parent/child likelihood (PAPER) or per-hop decay (HOP_DECAY), in (0, 1]; default 0.5."""
    sibling: float | None = None
    """Sibling likelihood, in (0, 1]; default 0.25."""
    unrelated: float | None = None
    """Unrelated likelihood, in (0, 1]; default 0.05."""
    new_place_likelihood: float | None = None
    """Likelihood of the "not yet mapped" hypothesis, in (0, unrelated]; default equal to unrelated."""
    top_k: int | None = None
    """Hypotheses reported per step, in [1, 100]; default 5."""
    heading_gain: float | None = None
    """Heading re-estimation gain in [0, 1]; default 0 (off).

    After each loop closure the session's heading-offset estimate moves by
    this gain times the angle between the odometry and the map, and later
    legs are turned by the estimate (1 trusts each closure fully, a small
    gain averages over many).
    """
    prune_below: float | None = None
    """Belief entries whose share is below this are dropped, in [0, 0.01]; default 1e-9."""
    heading_sd_rad: float | None = None
    """Relative-heading uncertainty of the motion model, radians in [0, pi]; default 0 (off, isotropic).

    With it the prediction spreads along an arc around the previous place
    rather than in every direction.
    """
    run_sigma_scale: float | None = None
    """Growth of the motion spread with the places created since the last recognised one, in [0, 10]; default 0 (off)."""
    keep_belief_on_create: bool | None = None
    """Keep the belief multimodal after a new place; default False (certain of the new place)."""
    new_place_sigmas: float | None = None
    """Where the "not yet mapped" hypothesis stands, in sigmas from the prediction, in (0, 10]; default gate_sigmas.

    Its motion weight is exp(-k^2/2), that of a place k sigmas away: below
    the gate, a lone candidate between k sigmas and the gate is taken only
    when its labels fit (the `semantic-gate` preset of the simulator uses 2
    with gate_sigmas 4 and heading_gain 0.3).
    """
    map_optimisation: bool | None = None
    """Optimise the map when a loop closes; default False (places stay where they were laid down).

    A step that recognises a known place other than the previous one solves
    the pose graph of the whole session; if the closure passes a chi-square
    test the places move (``Step.moved``) and later legs are turned by the
    smoothed heading. heading_gain is not applied while this is on.
    """
    heading_drift_sd_rad: float | None = None
    """The map optimiser's heading drift per leg walked, radians in (0.0001, pi]; default 0.05."""
    length_sd: float | None = None
    """The map optimiser's odometry length error per metre walked, in [0, 1]; default 0.02."""

    def to_pb(self) -> session_pb2.EngineParams:
        """Only the fields that were given are set, so proto3 presence tells the server what to default.

        Walks the dataclass's own fields rather than a list of names, so a
        field added above is sent without another edit; the names are the
        proto's (checked by the tests), and an enum left UNSPECIFIED is 0,
        which proto3 does not send either.
        """
        m = session_pb2.EngineParams()
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, enum.IntEnum):
                setattr(m, f.name, pb_enum(value))
            elif value is not None:
                setattr(m, f.name, value)
        return m


@dataclass(frozen=True)
class SessionInfo:
    """Summary of a walking session."""

    id: str
    ontology: str
    ontology_version: int
    ontology_hash: str
    params: dict[str, Any]
    created_at: str
    steps: int
    place_count: int
    graph_iri: str
    language: str
    origin: GeoOrigin | None = None
    """Where the map lies on the Earth; None: not georeferenced (local metres only)."""

    @classmethod
    def from_pb(cls, m: session_pb2.SessionInfo) -> SessionInfo:
        return cls(
            id=m.id,
            ontology=m.ontology,
            ontology_version=m.ontology_version,
            ontology_hash=m.ontology_hash,
            params=json.loads(m.params_json) if m.params_json else {},
            created_at=m.created_at,
            steps=m.steps,
            place_count=m.place_count,
            graph_iri=m.graph_iri,
            language=m.language,
            origin=GeoOrigin.from_pb(m.origin) if m.HasField("origin") else None,
        )


@dataclass(frozen=True)
class LabelMatch:
    """How one observed label scored against a place."""

    observed: OntologyClass
    matched: OntologyClass | None
    relation: Relation
    likelihood: float

    @classmethod
    def from_pb(cls, m: session_pb2.LabelMatch) -> LabelMatch:
        return cls(
            observed=OntologyClass.from_pb(m.observed),
            matched=OntologyClass.from_pb(m.matched) if m.HasField("matched") and m.matched.iri else None,
            relation=Relation.from_pb(m.relation),
            likelihood=m.likelihood,
        )


@dataclass(frozen=True)
class Hypothesis:
    """One existing place's share of the posterior after a step."""

    place_id: int
    posterior: float
    motion_factor: float
    observation_factor: float
    matches: tuple[LabelMatch, ...]

    @classmethod
    def from_pb(cls, m: session_pb2.Hypothesis) -> Hypothesis:
        return cls(
            place_id=m.place_id,
            posterior=m.posterior,
            motion_factor=m.motion_factor,
            observation_factor=m.observation_factor,
            matches=tuple(LabelMatch.from_pb(x) for x in m.matches),
        )


@dataclass(frozen=True)
class ClosureCheck:
    """The chi-square test (2 degrees of freedom) of the loop a step closed."""

    delta_chi2: float
    """The rise of the optimised cost the closure caused."""
    accepted: bool
    """Whether it passed (at most 9.21) and moved the map."""


@dataclass(frozen=True)
class Step:
    """What one localization step found: where the walker is now and the posterior."""

    step: int
    place_id: int
    position: Point
    created: bool
    loop_closed: bool
    new_place_probability: float
    top: tuple[Hypothesis, ...]
    moved: tuple[tuple[int, Point], ...] = ()
    """The places this step's map optimisation moved, as (place id, new position)."""
    closure: ClosureCheck | None = None
    """The test of the loop this step closed, when it optimised the map."""
    commit_token: str = field(default="", compare=False)
    """Where the step is in the server's step log: pass it to ``query(..., commit_tokens=[...])``
    and the query sees this step, on any process of a cluster (read-your-writes). Not part of a
    step's equality: the same walk in another session or on another server is the same steps."""

    @classmethod
    def from_pb(cls, m: session_pb2.LocalizeResponse) -> Step:
        return cls(
            step=m.step,
            place_id=m.place_id,
            position=Point.from_pb(m.position),
            created=m.created,
            loop_closed=m.loop_closed,
            new_place_probability=m.new_place_probability,
            top=tuple(Hypothesis.from_pb(h) for h in m.top),
            moved=tuple((p.place_id, Point.from_pb(p.position)) for p in m.moved),
            closure=ClosureCheck(m.closure.delta_chi2, m.closure.accepted) if m.HasField("closure") else None,
            commit_token=m.commit_token,
        )


@dataclass(frozen=True)
class Observation:
    """One step to send: what is seen, and the motion since the last place.

    Give either ``legs`` (walked in order) or ``displacement`` (dx, dy in
    metres); neither means the walker did not move.
    """

    labels: tuple[str, ...]
    legs: tuple[Leg, ...] = ()
    displacement: tuple[float, float] | None = None

    def odometry_pb(self) -> types_pb2.Odometry:
        if self.legs and self.displacement is not None:
            raise ValueError("give legs or a displacement, not both")
        if self.displacement is not None:
            dx, dy = self.displacement
            return types_pb2.Odometry(displacement=types_pb2.Displacement(dx_m=dx, dy_m=dy))
        if self.legs:
            return types_pb2.Odometry(
                legs=types_pb2.Legs(
                    legs=[
                        types_pb2.Leg(
                            heading_rad=l.heading_rad,
                            distance_m=l.distance_m,
                            heading_sd_rad=l.heading_sd_rad,
                            distance_sd_m=l.distance_sd_m,
                        )
                        for l in self.legs
                    ]
                )
            )
        return types_pb2.Odometry()


@dataclass(frozen=True)
class ObservedClass:
    """A class observed at a place and how many times."""

    ontology_class: OntologyClass
    count: int


@dataclass(frozen=True)
class SaidWord:
    """A word said at a place and how many times."""

    word: str
    count: int


@dataclass(frozen=True)
class Place:
    """A place of a map with what was seen and said there and the current belief."""

    id: int
    position: Point
    classes: tuple[ObservedClass, ...]
    words: tuple[SaidWord, ...]
    visits: int
    belief: float

    @property
    def labels(self) -> tuple[str, ...]:
        """Display labels of the classes seen here."""
        return tuple(c.ontology_class.label for c in self.classes)

    @classmethod
    def from_pb(cls, m: session_pb2.Place) -> Place:
        return cls(
            id=m.id,
            position=Point.from_pb(m.position),
            classes=tuple(ObservedClass(OntologyClass.from_pb(c.ontology_class), c.count) for c in m.classes),
            words=tuple(SaidWord(w.word, w.count) for w in m.words),
            visits=m.visits,
            belief=m.belief,
        )


@dataclass(frozen=True)
class Transition:
    """A walked transition between two places with its mean displacement."""

    from_place_id: int
    to_place_id: int
    dx_m: float
    dy_m: float
    count: int


@dataclass(frozen=True)
class Map:
    """A session's whole map and the current belief."""

    places: tuple[Place, ...]
    transitions: tuple[Transition, ...]
    current_place_id: int
    steps: int

    def place(self, place_id: int) -> Place:
        """The place with this id (``KeyError`` if there is none)."""
        for p in self.places:
            if p.id == place_id:
                return p
        raise KeyError(place_id)

    @classmethod
    def from_pb(cls, m: session_pb2.GetMapResponse) -> Map:
        return cls(
            places=tuple(Place.from_pb(p) for p in m.places),
            transitions=tuple(
                Transition(t.from_place_id, t.to_place_id, t.displacement.dx_m, t.displacement.dy_m, t.count)
                for t in m.transitions
            ),
            current_place_id=m.current_place_id,
            steps=m.steps,
        )


@dataclass(frozen=True)
class ExportedMap:
    """An exported map document and its media type."""

    content: bytes
    media_type: str

    def text(self) -> str:
        return self.content.decode("utf-8")


@dataclass(frozen=True)
class OntologyInfo:
    """Summary of one ontology version."""

    name: str
    version: int
    ontology_iri: str
    version_info: str
    class_count: int
    triple_count: int
    max_depth: int
    content_hash: str
    """The graph's identity: SHA-256 of its RDFC-1.0 canonical N-Quads."""
    warnings: tuple[str, ...]
    graph_iri: str
    session_count: int
    reasoning: Reasoning = Reasoning.NONE
    entailed_triples: int = 0
    preferred_namespaces: tuple[str, ...] = ()
    """Namespaces whose class wins a label several classes share, in order."""
    unchanged: bool = False
    """Set by ``load_ontology`` only: the latest version already had this content; no version was made."""

    @classmethod
    def from_pb(cls, m: ontology_pb2.OntologyInfo, unchanged: bool = False) -> OntologyInfo:
        return cls(
            name=m.name,
            version=m.version,
            ontology_iri=m.ontology_iri,
            version_info=m.version_info,
            class_count=m.class_count,
            triple_count=m.triple_count,
            max_depth=m.max_depth,
            content_hash=m.content_hash,
            warnings=tuple(m.warnings),
            graph_iri=m.graph_iri,
            session_count=m.session_count,
            reasoning=Reasoning(m.reasoning) if m.reasoning else Reasoning.NONE,
            entailed_triples=m.entailed_triples,
            preferred_namespaces=tuple(m.preferred_namespaces),
            unchanged=unchanged,
        )


@dataclass(frozen=True)
class Relatedness:
    """What Relate found: both classes, the relation of a to b and its likelihood."""

    a: OntologyClass
    b: OntologyClass
    relation: Relation
    likelihood: float


@dataclass(frozen=True)
class LikelihoodResult:
    """The likelihood of one observed label against the classes seen at a place."""

    likelihood: float
    matched: OntologyClass
    relation: Relation
    per_class: tuple[float, ...]


@dataclass(frozen=True)
class RawResult:
    """A SPARQL result document as the server serialised it."""

    data: bytes
    media_type: str
    row_count: int

    def text(self) -> str:
        return self.data.decode("utf-8")

