// The refinement and Newton steps of shared/docs/evolver/catalogue/clp.cmd (clp_hex.fe, the hexagon's
// 6-facet fan), without its eigenprobe, reporting each level in the benchmark's LEVEL format: the disk
// spans the hexagon of edge 1 (Brakke's frame, a = 2), 4 copies per cube of edge 2, so its area is the
// area per cubic cell of edge 1.
t0 := clock;
procedure level(integer lev) {
   printf "LEVEL %d facets %d vertices %d area %18.15f cellA(a=1) %18.15f clock %10.4f\n",
      lev, facet_count, vertex_count, total_area, total_area, clock - t0;
};
r; g 10; r; g 20; u; V; g 20; hessian; hessian; level(2);
r; u; V; hessian; hessian; level(3);
r; u; V; hessian; hessian; level(4);
r; hessian; hessian; level(5);
r; hessian; hessian; level(6);
r; hessian; hessian; level(7);
r; hessian; hessian; level(8);
q
