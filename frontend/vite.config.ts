import { defineConfig } from 'vitest/config';

// The backend serves dist/ at "/"; the API lives under /api/v1 on the same origin.
// In dev, proxy /api to a locally running backend (BACKEND_URL, default :8000).
export default defineConfig({
  base: './',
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
