from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ResultFormat(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    RESULT_FORMAT_UNSPECIFIED: _ClassVar[ResultFormat]
    RESULT_FORMAT_JSON: _ClassVar[ResultFormat]
    RESULT_FORMAT_XML: _ClassVar[ResultFormat]
    RESULT_FORMAT_CSV: _ClassVar[ResultFormat]
    RESULT_FORMAT_TSV: _ClassVar[ResultFormat]
    RESULT_FORMAT_TURTLE: _ClassVar[ResultFormat]
    RESULT_FORMAT_N_TRIPLES: _ClassVar[ResultFormat]
    RESULT_FORMAT_JSON_LD: _ClassVar[ResultFormat]
    RESULT_FORMAT_RDF_XML: _ClassVar[ResultFormat]
RESULT_FORMAT_UNSPECIFIED: ResultFormat
RESULT_FORMAT_JSON: ResultFormat
RESULT_FORMAT_XML: ResultFormat
RESULT_FORMAT_CSV: ResultFormat
RESULT_FORMAT_TSV: ResultFormat
RESULT_FORMAT_TURTLE: ResultFormat
RESULT_FORMAT_N_TRIPLES: ResultFormat
RESULT_FORMAT_JSON_LD: ResultFormat
RESULT_FORMAT_RDF_XML: ResultFormat

class QueryRequest(_message.Message):
    __slots__ = ("query", "sessions", "ontologies", "format", "timeout_ms", "row_limit", "commit_tokens")
    QUERY_FIELD_NUMBER: _ClassVar[int]
    SESSIONS_FIELD_NUMBER: _ClassVar[int]
    ONTOLOGIES_FIELD_NUMBER: _ClassVar[int]
    FORMAT_FIELD_NUMBER: _ClassVar[int]
    TIMEOUT_MS_FIELD_NUMBER: _ClassVar[int]
    ROW_LIMIT_FIELD_NUMBER: _ClassVar[int]
    COMMIT_TOKENS_FIELD_NUMBER: _ClassVar[int]
    query: str
    sessions: _containers.RepeatedScalarFieldContainer[str]
    ontologies: _containers.RepeatedScalarFieldContainer[str]
    format: ResultFormat
    timeout_ms: int
    row_limit: int
    commit_tokens: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, query: _Optional[str] = ..., sessions: _Optional[_Iterable[str]] = ..., ontologies: _Optional[_Iterable[str]] = ..., format: _Optional[_Union[ResultFormat, str]] = ..., timeout_ms: _Optional[int] = ..., row_limit: _Optional[int] = ..., commit_tokens: _Optional[_Iterable[str]] = ...) -> None: ...

class QueryResponse(_message.Message):
    __slots__ = ("data", "media_type", "row_count", "last")
    DATA_FIELD_NUMBER: _ClassVar[int]
    MEDIA_TYPE_FIELD_NUMBER: _ClassVar[int]
    ROW_COUNT_FIELD_NUMBER: _ClassVar[int]
    LAST_FIELD_NUMBER: _ClassVar[int]
    data: bytes
    media_type: str
    row_count: int
    last: bool
    def __init__(self, data: _Optional[bytes] = ..., media_type: _Optional[str] = ..., row_count: _Optional[int] = ..., last: _Optional[bool] = ...) -> None: ...
