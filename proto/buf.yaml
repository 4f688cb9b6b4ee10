# buf configuration: `buf lint` with the STANDARD rules over proto/.
version: v2
lint:
  use:
    - STANDARD
breaking:
  use:
    - FILE
