export * from "./client.js";
export { SemmapError } from "./errors.js";
export { Code } from "@connectrpc/connect";
