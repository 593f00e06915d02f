// The refinement and Newton steps of shared/docs/batwing/run_batwing.cmd (batwing96.fe, a converged L3 start
// built from the adjoint patch), without its diagnostics (eigenprobe, hcheck, dumps), reporting each level in
// the benchmark's LEVEL format: 24 * patch area is the area per cubic cell of edge 1 (Brakke's frame, a = 2).
procedure level(integer lev) {
   printf "LEVEL %d facets %d vertices %d area %18.15f cellA(a=1) %18.15f clock %10.4f\n",
      lev, facet_count, vertex_count, total_area, 24*total_area, clock - t0;
};
hessian; hessian; hessian; level(3);
r; hessian; hessian; hessian; level(4);
r; hessian; hessian; hessian; level(5);
r; hessian; hessian; level(6);
r; hessian; hessian; level(7);
q
