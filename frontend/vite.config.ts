import { defineConfig, type Plugin } from 'vitest/config';

// plotly.js's registry requires maplibre-gl's stylesheet for its map subplot; this app registers
// no map trace (see src/lib/plotly.ts), so the stylesheet (65 kB) is left out of the build.
const MAP_CSS = 'maplibre-gl/dist/maplibre-gl.css';
const noMapCss: Plugin = {
  name: 'no-map-css',
  enforce: 'pre',
  resolveId: (id) => (id === MAP_CSS ? '\0no-map-css' : null),
  load: (id) => (id === '\0no-map-css' ? 'export default {};' : null),
};

// The backend serves dist/ at "/"; the API lives under /api/v1 on the same origin.
// In dev, proxy /api to a locally running backend (BACKEND_URL, default :8000).
export default defineConfig({
  base: './',
  plugins: [noMapCss],
  build: {
    outDir: 'dist',
    chunkSizeWarningLimit: 4000,
    sourcemap: false,
  },
  server: {
    proxy: {
      '/api': process.env.BACKEND_URL ?? 'http://127.0.0.1:8000',
    },
  },
  test: {
    environment: 'node',
    include: ['tests/**/*.test.ts'],
  },
});
