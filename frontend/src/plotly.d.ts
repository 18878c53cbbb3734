// plotly.js's own modules (CommonJS, no types of their own): the core with the API and the
// scatter trace, and the trace modules registered on top of it (see src/lib/plotly.ts).
declare module 'plotly.js/lib/core' {
  import * as Plotly from 'plotly.js';
  const core: typeof Plotly & { register(modules: unknown): void };
  export default core;
}
declare module 'plotly.js/lib/parcoords' {
  const traceModule: unknown;
  export default traceModule;
}
declare module 'plotly.js/lib/scattergl' {
  const traceModule: unknown;
  export default traceModule;
}
