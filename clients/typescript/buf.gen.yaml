# `npm run generate`: TypeScript message and service descriptors from
# ../../proto with the local protoc-gen-es (node_modules/.bin, pinned in
# package.json), so generation needs no network and no remote plugins.
version: v2
inputs:
  - directory: ../../proto
plugins:
  - local: ../node_modules/.bin/protoc-gen-es
    out: src/gen
    include_imports: false
    opt:
      - target=ts
      - import_extension=js
clean: true
