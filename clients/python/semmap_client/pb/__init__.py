"""Generated protobuf and gRPC stubs of semmap.v1 (scripts/generate.py; do not edit)."""
