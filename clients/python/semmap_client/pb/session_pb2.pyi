from . import types_pb2 as _types_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class DecisionRule(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    DECISION_RULE_UNSPECIFIED: _ClassVar[DecisionRule]
    DECISION_RULE_BEST_PLACE: _ClassVar[DecisionRule]
    DECISION_RULE_EXISTING_MASS: _ClassVar[DecisionRule]

class LikelihoodModel(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    LIKELIHOOD_MODEL_UNSPECIFIED: _ClassVar[LikelihoodModel]
    LIKELIHOOD_MODEL_PAPER: _ClassVar[LikelihoodModel]
    LIKELIHOOD_MODEL_HOP_DECAY: _ClassVar[LikelihoodModel]

class MapFormat(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    MAP_FORMAT_UNSPECIFIED: _ClassVar[MapFormat]
    MAP_FORMAT_TURTLE: _ClassVar[MapFormat]
    MAP_FORMAT_JSON_LD: _ClassVar[MapFormat]
    MAP_FORMAT_GEOJSON: _ClassVar[MapFormat]
DECISION_RULE_UNSPECIFIED: DecisionRule
DECISION_RULE_BEST_PLACE: DecisionRule
DECISION_RULE_EXISTING_MASS: DecisionRule
LIKELIHOOD_MODEL_UNSPECIFIED: LikelihoodModel
LIKELIHOOD_MODEL_PAPER: LikelihoodModel
LIKELIHOOD_MODEL_HOP_DECAY: LikelihoodModel
MAP_FORMAT_UNSPECIFIED: MapFormat
MAP_FORMAT_TURTLE: MapFormat
MAP_FORMAT_JSON_LD: MapFormat
MAP_FORMAT_GEOJSON: MapFormat

class EngineParams(_message.Message):
    __slots__ = ("semantic", "sigma0_m", "sigma_per_m", "gate_sigmas", "threshold", "rule", "likelihood_model", "same", "parent_child", "sibling", "unrelated", "new_place_likelihood", "top_k", "heading_gain", "prune_below", "heading_sd_rad", "run_sigma_scale", "keep_belief_on_create", "new_place_sigmas", "map_optimisation", "heading_drift_sd_rad", "length_sd")
    SEMANTIC_FIELD_NUMBER: _ClassVar[int]
    SIGMA0_M_FIELD_NUMBER: _ClassVar[int]
    SIGMA_PER_M_FIELD_NUMBER: _ClassVar[int]
    GATE_SIGMAS_FIELD_NUMBER: _ClassVar[int]
    THRESHOLD_FIELD_NUMBER: _ClassVar[int]
    RULE_FIELD_NUMBER: _ClassVar[int]
    LIKELIHOOD_MODEL_FIELD_NUMBER: _ClassVar[int]
    SAME_FIELD_NUMBER: _ClassVar[int]
    PARENT_CHILD_FIELD_NUMBER: _ClassVar[int]
    SIBLING_FIELD_NUMBER: _ClassVar[int]
    UNRELATED_FIELD_NUMBER: _ClassVar[int]
    NEW_PLACE_LIKELIHOOD_FIELD_NUMBER: _ClassVar[int]
    TOP_K_FIELD_NUMBER: _ClassVar[int]
    HEADING_GAIN_FIELD_NUMBER: _ClassVar[int]
    PRUNE_BELOW_FIELD_NUMBER: _ClassVar[int]
    HEADING_SD_RAD_FIELD_NUMBER: _ClassVar[int]
    RUN_SIGMA_SCALE_FIELD_NUMBER: _ClassVar[int]
    KEEP_BELIEF_ON_CREATE_FIELD_NUMBER: _ClassVar[int]
    NEW_PLACE_SIGMAS_FIELD_NUMBER: _ClassVar[int]
    MAP_OPTIMISATION_FIELD_NUMBER: _ClassVar[int]
    HEADING_DRIFT_SD_RAD_FIELD_NUMBER: _ClassVar[int]
    LENGTH_SD_FIELD_NUMBER: _ClassVar[int]
    semantic: bool
    sigma0_m: float
    sigma_per_m: float
    gate_sigmas: float
    threshold: float
    rule: DecisionRule
    likelihood_model: LikelihoodModel
    same: float
    parent_child: float
    sibling: float
    unrelated: float
    new_place_likelihood: float
    top_k: int
    heading_gain: float
    prune_below: float
    heading_sd_rad: float
    run_sigma_scale: float
    keep_belief_on_create: bool
    new_place_sigmas: float
    map_optimisation: bool
    heading_drift_sd_rad: float
    length_sd: float
    def __init__(self, semantic: _Optional[bool] = ..., sigma0_m: _Optional[float] = ..., sigma_per_m: _Optional[float] = ..., gate_sigmas: _Optional[float] = ..., threshold: _Optional[float] = ..., rule: _Optional[_Union[DecisionRule, str]] = ..., likelihood_model: _Optional[_Union[LikelihoodModel, str]] = ..., same: _Optional[float] = ..., parent_child: _Optional[float] = ..., sibling: _Optional[float] = ..., unrelated: _Optional[float] = ..., new_place_likelihood: _Optional[float] = ..., top_k: _Optional[int] = ..., heading_gain: _Optional[float] = ..., prune_below: _Optional[float] = ..., heading_sd_rad: _Optional[float] = ..., run_sigma_scale: _Optional[float] = ..., keep_belief_on_create: _Optional[bool] = ..., new_place_sigmas: _Optional[float] = ..., map_optimisation: _Optional[bool] = ..., heading_drift_sd_rad: _Optional[float] = ..., length_sd: _Optional[float] = ...) -> None: ...

class SessionInfo(_message.Message):
    __slots__ = ("id", "ontology", "ontology_version", "ontology_hash", "params_json", "created_at", "steps", "place_count", "graph_iri", "language", "origin")
    ID_FIELD_NUMBER: _ClassVar[int]
    ONTOLOGY_FIELD_NUMBER: _ClassVar[int]
    ONTOLOGY_VERSION_FIELD_NUMBER: _ClassVar[int]
    ONTOLOGY_HASH_FIELD_NUMBER: _ClassVar[int]
    PARAMS_JSON_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    PLACE_COUNT_FIELD_NUMBER: _ClassVar[int]
    GRAPH_IRI_FIELD_NUMBER: _ClassVar[int]
    LANGUAGE_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_FIELD_NUMBER: _ClassVar[int]
    id: str
    ontology: str
    ontology_version: int
    ontology_hash: str
    params_json: str
    created_at: str
    steps: int
    place_count: int
    graph_iri: str
    language: str
    origin: _types_pb2.GeoOrigin
    def __init__(self, id: _Optional[str] = ..., ontology: _Optional[str] = ..., ontology_version: _Optional[int] = ..., ontology_hash: _Optional[str] = ..., params_json: _Optional[str] = ..., created_at: _Optional[str] = ..., steps: _Optional[int] = ..., place_count: _Optional[int] = ..., graph_iri: _Optional[str] = ..., language: _Optional[str] = ..., origin: _Optional[_Union[_types_pb2.GeoOrigin, _Mapping]] = ...) -> None: ...

class CreateSessionRequest(_message.Message):
    __slots__ = ("ontology", "params", "session_id", "language", "origin")
    ONTOLOGY_FIELD_NUMBER: _ClassVar[int]
    PARAMS_FIELD_NUMBER: _ClassVar[int]
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    LANGUAGE_FIELD_NUMBER: _ClassVar[int]
    ORIGIN_FIELD_NUMBER: _ClassVar[int]
    ontology: str
    params: EngineParams
    session_id: str
    language: str
    origin: _types_pb2.GeoOrigin
    def __init__(self, ontology: _Optional[str] = ..., params: _Optional[_Union[EngineParams, _Mapping]] = ..., session_id: _Optional[str] = ..., language: _Optional[str] = ..., origin: _Optional[_Union[_types_pb2.GeoOrigin, _Mapping]] = ...) -> None: ...

class CreateSessionResponse(_message.Message):
    __slots__ = ("session",)
    SESSION_FIELD_NUMBER: _ClassVar[int]
    session: SessionInfo
    def __init__(self, session: _Optional[_Union[SessionInfo, _Mapping]] = ...) -> None: ...

class GetSessionRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class GetSessionResponse(_message.Message):
    __slots__ = ("session",)
    SESSION_FIELD_NUMBER: _ClassVar[int]
    session: SessionInfo
    def __init__(self, session: _Optional[_Union[SessionInfo, _Mapping]] = ...) -> None: ...

class ListSessionsRequest(_message.Message):
    __slots__ = ("page_size", "page_token")
    PAGE_SIZE_FIELD_NUMBER: _ClassVar[int]
    PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    page_size: int
    page_token: str
    def __init__(self, page_size: _Optional[int] = ..., page_token: _Optional[str] = ...) -> None: ...

class ListSessionsResponse(_message.Message):
    __slots__ = ("sessions", "next_page_token")
    SESSIONS_FIELD_NUMBER: _ClassVar[int]
    NEXT_PAGE_TOKEN_FIELD_NUMBER: _ClassVar[int]
    sessions: _containers.RepeatedCompositeFieldContainer[SessionInfo]
    next_page_token: str
    def __init__(self, sessions: _Optional[_Iterable[_Union[SessionInfo, _Mapping]]] = ..., next_page_token: _Optional[str] = ...) -> None: ...

class DeleteSessionRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class DeleteSessionResponse(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class MigrateSessionRequest(_message.Message):
    __slots__ = ("session_id", "ontology_version")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    ONTOLOGY_VERSION_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    ontology_version: int
    def __init__(self, session_id: _Optional[str] = ..., ontology_version: _Optional[int] = ...) -> None: ...

class MigrateSessionResponse(_message.Message):
    __slots__ = ("session", "previous_version")
    SESSION_FIELD_NUMBER: _ClassVar[int]
    PREVIOUS_VERSION_FIELD_NUMBER: _ClassVar[int]
    session: SessionInfo
    previous_version: int
    def __init__(self, session: _Optional[_Union[SessionInfo, _Mapping]] = ..., previous_version: _Optional[int] = ...) -> None: ...

class LocalizeRequest(_message.Message):
    __slots__ = ("session_id", "odometry", "labels")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    ODOMETRY_FIELD_NUMBER: _ClassVar[int]
    LABELS_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    odometry: _types_pb2.Odometry
    labels: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, session_id: _Optional[str] = ..., odometry: _Optional[_Union[_types_pb2.Odometry, _Mapping]] = ..., labels: _Optional[_Iterable[str]] = ...) -> None: ...

class LabelMatch(_message.Message):
    __slots__ = ("observed", "matched", "relation", "likelihood")
    OBSERVED_FIELD_NUMBER: _ClassVar[int]
    MATCHED_FIELD_NUMBER: _ClassVar[int]
    RELATION_FIELD_NUMBER: _ClassVar[int]
    LIKELIHOOD_FIELD_NUMBER: _ClassVar[int]
    observed: _types_pb2.OntologyClass
    matched: _types_pb2.OntologyClass
    relation: _types_pb2.Relation
    likelihood: float
    def __init__(self, observed: _Optional[_Union[_types_pb2.OntologyClass, _Mapping]] = ..., matched: _Optional[_Union[_types_pb2.OntologyClass, _Mapping]] = ..., relation: _Optional[_Union[_types_pb2.Relation, _Mapping]] = ..., likelihood: _Optional[float] = ...) -> None: ...

class Hypothesis(_message.Message):
    __slots__ = ("place_id", "posterior", "motion_factor", "observation_factor", "matches")
    PLACE_ID_FIELD_NUMBER: _ClassVar[int]
    POSTERIOR_FIELD_NUMBER: _ClassVar[int]
    MOTION_FACTOR_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FACTOR_FIELD_NUMBER: _ClassVar[int]
    MATCHES_FIELD_NUMBER: _ClassVar[int]
    place_id: int
    posterior: float
    motion_factor: float
    observation_factor: float
    matches: _containers.RepeatedCompositeFieldContainer[LabelMatch]
    def __init__(self, place_id: _Optional[int] = ..., posterior: _Optional[float] = ..., motion_factor: _Optional[float] = ..., observation_factor: _Optional[float] = ..., matches: _Optional[_Iterable[_Union[LabelMatch, _Mapping]]] = ...) -> None: ...

class LocalizeResponse(_message.Message):
    __slots__ = ("place_id", "position", "created", "loop_closed", "new_place_probability", "top", "step", "moved", "closure", "commit_token")
    PLACE_ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    CREATED_FIELD_NUMBER: _ClassVar[int]
    LOOP_CLOSED_FIELD_NUMBER: _ClassVar[int]
    NEW_PLACE_PROBABILITY_FIELD_NUMBER: _ClassVar[int]
    TOP_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    MOVED_FIELD_NUMBER: _ClassVar[int]
    CLOSURE_FIELD_NUMBER: _ClassVar[int]
    COMMIT_TOKEN_FIELD_NUMBER: _ClassVar[int]
    place_id: int
    position: _types_pb2.Point
    created: bool
    loop_closed: bool
    new_place_probability: float
    top: _containers.RepeatedCompositeFieldContainer[Hypothesis]
    step: int
    moved: _containers.RepeatedCompositeFieldContainer[MovedPlace]
    closure: ClosureCheck
    commit_token: str
    def __init__(self, place_id: _Optional[int] = ..., position: _Optional[_Union[_types_pb2.Point, _Mapping]] = ..., created: _Optional[bool] = ..., loop_closed: _Optional[bool] = ..., new_place_probability: _Optional[float] = ..., top: _Optional[_Iterable[_Union[Hypothesis, _Mapping]]] = ..., step: _Optional[int] = ..., moved: _Optional[_Iterable[_Union[MovedPlace, _Mapping]]] = ..., closure: _Optional[_Union[ClosureCheck, _Mapping]] = ..., commit_token: _Optional[str] = ...) -> None: ...

class MovedPlace(_message.Message):
    __slots__ = ("place_id", "position")
    PLACE_ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    place_id: int
    position: _types_pb2.Point
    def __init__(self, place_id: _Optional[int] = ..., position: _Optional[_Union[_types_pb2.Point, _Mapping]] = ...) -> None: ...

class ClosureCheck(_message.Message):
    __slots__ = ("delta_chi2", "accepted")
    DELTA_CHI2_FIELD_NUMBER: _ClassVar[int]
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    delta_chi2: float
    accepted: bool
    def __init__(self, delta_chi2: _Optional[float] = ..., accepted: _Optional[bool] = ...) -> None: ...

class WalkRequest(_message.Message):
    __slots__ = ("session_id", "odometry", "labels")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    ODOMETRY_FIELD_NUMBER: _ClassVar[int]
    LABELS_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    odometry: _types_pb2.Odometry
    labels: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, session_id: _Optional[str] = ..., odometry: _Optional[_Union[_types_pb2.Odometry, _Mapping]] = ..., labels: _Optional[_Iterable[str]] = ...) -> None: ...

class WalkResponse(_message.Message):
    __slots__ = ("step", "error")
    STEP_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    step: LocalizeResponse
    error: StepError
    def __init__(self, step: _Optional[_Union[LocalizeResponse, _Mapping]] = ..., error: _Optional[_Union[StepError, _Mapping]] = ...) -> None: ...

class StepError(_message.Message):
    __slots__ = ("code", "message")
    CODE_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    code: int
    message: str
    def __init__(self, code: _Optional[int] = ..., message: _Optional[str] = ...) -> None: ...

class Place(_message.Message):
    __slots__ = ("id", "position", "classes", "words", "visits", "belief")
    ID_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    CLASSES_FIELD_NUMBER: _ClassVar[int]
    WORDS_FIELD_NUMBER: _ClassVar[int]
    VISITS_FIELD_NUMBER: _ClassVar[int]
    BELIEF_FIELD_NUMBER: _ClassVar[int]
    id: int
    position: _types_pb2.Point
    classes: _containers.RepeatedCompositeFieldContainer[ObservedClass]
    words: _containers.RepeatedCompositeFieldContainer[SaidWord]
    visits: int
    belief: float
    def __init__(self, id: _Optional[int] = ..., position: _Optional[_Union[_types_pb2.Point, _Mapping]] = ..., classes: _Optional[_Iterable[_Union[ObservedClass, _Mapping]]] = ..., words: _Optional[_Iterable[_Union[SaidWord, _Mapping]]] = ..., visits: _Optional[int] = ..., belief: _Optional[float] = ...) -> None: ...

class ObservedClass(_message.Message):
    __slots__ = ("ontology_class", "count")
    ONTOLOGY_CLASS_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    ontology_class: _types_pb2.OntologyClass
    count: int
    def __init__(self, ontology_class: _Optional[_Union[_types_pb2.OntologyClass, _Mapping]] = ..., count: _Optional[int] = ...) -> None: ...

class SaidWord(_message.Message):
    __slots__ = ("word", "count")
    WORD_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    word: str
    count: int
    def __init__(self, word: _Optional[str] = ..., count: _Optional[int] = ...) -> None: ...

class Transition(_message.Message):
    __slots__ = ("from_place_id", "to_place_id", "displacement", "count")
    FROM_PLACE_ID_FIELD_NUMBER: _ClassVar[int]
    TO_PLACE_ID_FIELD_NUMBER: _ClassVar[int]
    DISPLACEMENT_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    from_place_id: int
    to_place_id: int
    displacement: _types_pb2.Displacement
    count: int
    def __init__(self, from_place_id: _Optional[int] = ..., to_place_id: _Optional[int] = ..., displacement: _Optional[_Union[_types_pb2.Displacement, _Mapping]] = ..., count: _Optional[int] = ...) -> None: ...

class GetMapRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class GetMapResponse(_message.Message):
    __slots__ = ("places", "transitions", "current_place_id", "steps")
    PLACES_FIELD_NUMBER: _ClassVar[int]
    TRANSITIONS_FIELD_NUMBER: _ClassVar[int]
    CURRENT_PLACE_ID_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    places: _containers.RepeatedCompositeFieldContainer[Place]
    transitions: _containers.RepeatedCompositeFieldContainer[Transition]
    current_place_id: int
    steps: int
    def __init__(self, places: _Optional[_Iterable[_Union[Place, _Mapping]]] = ..., transitions: _Optional[_Iterable[_Union[Transition, _Mapping]]] = ..., current_place_id: _Optional[int] = ..., steps: _Optional[int] = ...) -> None: ...

class WatchSessionRequest(_message.Message):
    __slots__ = ("session_id", "min_interval_ms")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    MIN_INTERVAL_MS_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    min_interval_ms: int
    def __init__(self, session_id: _Optional[str] = ..., min_interval_ms: _Optional[int] = ...) -> None: ...

class WatchSessionResponse(_message.Message):
    __slots__ = ("map",)
    MAP_FIELD_NUMBER: _ClassVar[int]
    map: GetMapResponse
    def __init__(self, map: _Optional[_Union[GetMapResponse, _Mapping]] = ...) -> None: ...

class ExportMapRequest(_message.Message):
    __slots__ = ("session_id", "format")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    FORMAT_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    format: MapFormat
    def __init__(self, session_id: _Optional[str] = ..., format: _Optional[_Union[MapFormat, str]] = ...) -> None: ...

class ExportMapResponse(_message.Message):
    __slots__ = ("content", "media_type")
    CONTENT_FIELD_NUMBER: _ClassVar[int]
    MEDIA_TYPE_FIELD_NUMBER: _ClassVar[int]
    content: bytes
    media_type: str
    def __init__(self, content: _Optional[bytes] = ..., media_type: _Optional[str] = ...) -> None: ...

class ImportMapRequest(_message.Message):
    __slots__ = ("content", "format", "session", "start_place_id")
    CONTENT_FIELD_NUMBER: _ClassVar[int]
    FORMAT_FIELD_NUMBER: _ClassVar[int]
    SESSION_FIELD_NUMBER: _ClassVar[int]
    START_PLACE_ID_FIELD_NUMBER: _ClassVar[int]
    content: bytes
    format: MapFormat
    session: CreateSessionRequest
    start_place_id: int
    def __init__(self, content: _Optional[bytes] = ..., format: _Optional[_Union[MapFormat, str]] = ..., session: _Optional[_Union[CreateSessionRequest, _Mapping]] = ..., start_place_id: _Optional[int] = ...) -> None: ...

class ImportMapResponse(_message.Message):
    __slots__ = ("session",)
    SESSION_FIELD_NUMBER: _ClassVar[int]
    session: SessionInfo
    def __init__(self, session: _Optional[_Union[SessionInfo, _Mapping]] = ...) -> None: ...
