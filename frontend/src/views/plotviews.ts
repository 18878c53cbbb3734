/** The views that draw plots (they pull in plotly.js); main.ts imports this chunk lazily. */
export { compareView } from './compare';
export { recordingView } from './recording';
export { sharedView } from './shared';
export { solutionView } from './solution';
export { sweepView } from './sweep';
