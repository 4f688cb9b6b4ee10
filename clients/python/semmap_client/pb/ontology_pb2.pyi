from . import types_pb2 as _types_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class RdfFormat(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    RDF_FORMAT_UNSPECIFIED: _ClassVar[RdfFormat]
    RDF_FORMAT_TURTLE: _ClassVar[RdfFormat]
    RDF_FORMAT_RDF_XML: _ClassVar[RdfFormat]
    RDF_FORMAT_N_TRIPLES: _ClassVar[RdfFormat]
    RDF_FORMAT_JSON_LD: _ClassVar[RdfFormat]
    RDF_FORMAT_N_QUADS: _ClassVar[RdfFormat]
    RDF_FORMAT_TRIG: _ClassVar[RdfFormat]

class Reasoning(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    REASONING_UNSPECIFIED: _ClassVar[Reasoning]
    REASONING_NONE: _ClassVar[Reasoning]
    REASONING_RDFS: _ClassVar[Reasoning]
    REASONING_OWL_RL: _ClassVar[Reasoning]
RDF_FORMAT_UNSPECIFIED: RdfFormat
RDF_FORMAT_TURTLE: RdfFormat
RDF_FORMAT_RDF_XML: RdfFormat
RDF_FORMAT_N_TRIPLES: RdfFormat
RDF_FORMAT_JSON_LD: RdfFormat
RDF_FORMAT_N_QUADS: RdfFormat
RDF_FORMAT_TRIG: RdfFormat
REASONING_UNSPECIFIED: Reasoning
REASONING_NONE: Reasoning
REASONING_RDFS: Reasoning
REASONING_OWL_RL: Reasoning

class OntologyInfo(_message.Message):
    __slots__ = ("name", "version", "ontology_iri", "version_info", "class_count", "triple_count", "max_depth", "content_hash", "warnings", "graph_iri", "session_count", "reasoning", "entailed_triples", "preferred_namespaces")
    NAME_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    ONTOLOGY_IRI_FIELD_NUMBER: _ClassVar[int]
    VERSION_INFO_FIELD_NUMBER: _ClassVar[int]
    CLASS_COUNT_FIELD_NUMBER: _ClassVar[int]
    TRIPLE_COUNT_FIELD_NUMBER: _ClassVar[int]
    MAX_DEPTH_FIELD_NUMBER: _ClassVar[int]
    CONTENT_HASH_FIELD_NUMBER: _ClassVar[int]
    WARNINGS_FIELD_NUMBER: _ClassVar[int]
    GRAPH_IRI_FIELD_NUMBER: _ClassVar[int]
    SESSION_COUNT_FIELD_NUMBER: _ClassVar[int]
    REASONING_FIELD_NUMBER: _ClassVar[int]
    ENTAILED_TRIPLES_FIELD_NUMBER: _ClassVar[int]
    PREFERRED_NAMESPACES_FIELD_NUMBER: _ClassVar[int]
    name: str
    version: int
    ontology_iri: str
    version_info: str
    class_count: int
    triple_count: int
    max_depth: int
    content_hash: str
    warnings: _containers.RepeatedScalarFieldContainer[str]
    graph_iri: str
    session_count: int
    reasoning: Reasoning
    entailed_triples: int
    preferred_namespaces: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, name: _Optional[str] = ..., version: _Optional[int] = ..., ontology_iri: _Optional[str] = ..., version_info: _Optional[str] = ..., class_count: _Optional[int] = ..., triple_count: _Optional[int] = ..., max_depth: _Optional[int] = ..., content_hash: _Optional[str] = ..., warnings: _Optional[_Iterable[str]] = ..., graph_iri: _Optional[str] = ..., session_count: _Optional[int] = ..., reasoning: _Optional[_Union[Reasoning, str]] = ..., entailed_triples: _Optional[int] = ..., preferred_namespaces: _Optional[_Iterable[str]] = ...) -> None: ...

class LoadOntologyRequest(_message.Message):
    __slots__ = ("name", "content", "format", "file_name", "graphs", "reasoning", "preferred_namespaces")
    NAME_FIELD_NUMBER: _ClassVar[int]
    CONTENT_FIELD_NUMBER: _ClassVar[int]
    FORMAT_FIELD_NUMBER: _ClassVar[int]
    FILE_NAME_FIELD_NUMBER: _ClassVar[int]
    GRAPHS_FIELD_NUMBER: _ClassVar[int]
    REASONING_FIELD_NUMBER: _ClassVar[int]
    PREFERRED_NAMESPACES_FIELD_NUMBER: _ClassVar[int]
    name: str
    content: bytes
    format: RdfFormat
    file_name: str
    graphs: _containers.RepeatedScalarFieldContainer[str]
    reasoning: Reasoning
    preferred_namespaces: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, name: _Optional[str] = ..., content: _Optional[bytes] = ..., format: _Optional[_Union[RdfFormat, str]] = ..., file_name: _Optional[str] = ..., graphs: _Optional[_Iterable[str]] = ..., reasoning: _Optional[_Union[Reasoning, str]] = ..., preferred_namespaces: _Optional[_Iterable[str]] = ...) -> None: ...

class LoadOntologyResponse(_message.Message):
    __slots__ = ("ontology", "unchanged")
    ONTOLOGY_FIELD_NUMBER: _ClassVar[int]
    UNCHANGED_FIELD_NUMBER: _ClassVar[int]
    ontology: OntologyInfo
    unchanged: bool
    def __init__(self, ontology: _Optional[_Union[OntologyInfo, _Mapping]] = ..., unchanged: _Optional[bool] = ...) -> None: ...

class ListOntologiesRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListOntologiesResponse(_message.Message):
    __slots__ = ("ontologies",)
    ONTOLOGIES_FIELD_NUMBER: _ClassVar[int]
    ontologies: _containers.RepeatedCompositeFieldContainer[OntologyInfo]
    def __init__(self, ontologies: _Optional[_Iterable[_Union[OntologyInfo, _Mapping]]] = ...) -> None: ...

class GetOntologyRequest(_message.Message):
    __slots__ = ("name", "version")
    NAME_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    name: str
    version: int
    def __init__(self, name: _Optional[str] = ..., version: _Optional[int] = ...) -> None: ...

class GetOntologyResponse(_message.Message):
    __slots__ = ("ontology",)
    ONTOLOGY_FIELD_NUMBER: _ClassVar[int]
    ontology: OntologyInfo
    def __init__(self, ontology: _Optional[_Union[OntologyInfo, _Mapping]] = ...) -> None: ...

class DeleteOntologyRequest(_message.Message):
    __slots__ = ("name",)
    NAME_FIELD_NUMBER: _ClassVar[int]
    name: str
    def __init__(self, name: _Optional[str] = ...) -> None: ...

class DeleteOntologyResponse(_message.Message):
    __slots__ = ("versions_deleted",)
    VERSIONS_DELETED_FIELD_NUMBER: _ClassVar[int]
    versions_deleted: int
    def __init__(self, versions_deleted: _Optional[int] = ...) -> None: ...

class ResolveLabelRequest(_message.Message):
    __slots__ = ("ontology", "label", "language")
    ONTOLOGY_FIELD_NUMBER: _ClassVar[int]
    LABEL_FIELD_NUMBER: _ClassVar[int]
    LANGUAGE_FIELD_NUMBER: _ClassVar[int]
    ontology: str
    label: str
    language: str
    def __init__(self, ontology: _Optional[str] = ..., label: _Optional[str] = ..., language: _Optional[str] = ...) -> None: ...

class ResolveLabelResponse(_message.Message):
    __slots__ = ("classes", "ambiguous")
    CLASSES_FIELD_NUMBER: _ClassVar[int]
    AMBIGUOUS_FIELD_NUMBER: _ClassVar[int]
    classes: _containers.RepeatedCompositeFieldContainer[_types_pb2.OntologyClass]
    ambiguous: int
    def __init__(self, classes: _Optional[_Iterable[_Union[_types_pb2.OntologyClass, _Mapping]]] = ..., ambiguous: _Optional[int] = ...) -> None: ...

class RelateRequest(_message.Message):
    __slots__ = ("ontology", "a", "b", "language")
    ONTOLOGY_FIELD_NUMBER: _ClassVar[int]
    A_FIELD_NUMBER: _ClassVar[int]
    B_FIELD_NUMBER: _ClassVar[int]
    LANGUAGE_FIELD_NUMBER: _ClassVar[int]
    ontology: str
    a: str
    b: str
    language: str
    def __init__(self, ontology: _Optional[str] = ..., a: _Optional[str] = ..., b: _Optional[str] = ..., language: _Optional[str] = ...) -> None: ...

class RelateResponse(_message.Message):
    __slots__ = ("a", "b", "relation", "likelihood")
    A_FIELD_NUMBER: _ClassVar[int]
    B_FIELD_NUMBER: _ClassVar[int]
    RELATION_FIELD_NUMBER: _ClassVar[int]
    LIKELIHOOD_FIELD_NUMBER: _ClassVar[int]
    a: _types_pb2.OntologyClass
    b: _types_pb2.OntologyClass
    relation: _types_pb2.Relation
    likelihood: float
    def __init__(self, a: _Optional[_Union[_types_pb2.OntologyClass, _Mapping]] = ..., b: _Optional[_Union[_types_pb2.OntologyClass, _Mapping]] = ..., relation: _Optional[_Union[_types_pb2.Relation, _Mapping]] = ..., likelihood: _Optional[float] = ...) -> None: ...

class LikelihoodRequest(_message.Message):
    __slots__ = ("ontology", "observed", "seen", "language")
    ONTOLOGY_FIELD_NUMBER: _ClassVar[int]
    OBSERVED_FIELD_NUMBER: _ClassVar[int]
    SEEN_FIELD_NUMBER: _ClassVar[int]
    LANGUAGE_FIELD_NUMBER: _ClassVar[int]
    ontology: str
    observed: str
    seen: _containers.RepeatedScalarFieldContainer[str]
    language: str
    def __init__(self, ontology: _Optional[str] = ..., observed: _Optional[str] = ..., seen: _Optional[_Iterable[str]] = ..., language: _Optional[str] = ...) -> None: ...

class LikelihoodResponse(_message.Message):
    __slots__ = ("likelihood", "matched", "relation", "per_class")
    LIKELIHOOD_FIELD_NUMBER: _ClassVar[int]
    MATCHED_FIELD_NUMBER: _ClassVar[int]
    RELATION_FIELD_NUMBER: _ClassVar[int]
    PER_CLASS_FIELD_NUMBER: _ClassVar[int]
    likelihood: float
    matched: _types_pb2.OntologyClass
    relation: _types_pb2.Relation
    per_class: _containers.RepeatedScalarFieldContainer[float]
    def __init__(self, likelihood: _Optional[float] = ..., matched: _Optional[_Union[_types_pb2.OntologyClass, _Mapping]] = ..., relation: _Optional[_Union[_types_pb2.Relation, _Mapping]] = ..., per_class: _Optional[_Iterable[float]] = ...) -> None: ...
