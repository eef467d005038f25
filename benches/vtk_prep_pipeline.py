"""The VTK equivalent of `mcube RAW ... --smooth 20 --decimate 0.1 -o OUT.stl`: read the raw
samples, vtkFlyingEdges3D at the iso value, vtkWindowedSincPolyDataFilter (20 iterations,
pass band 0.1), vtkQuadricDecimation (target reduction 0.9), binary STL. Used by
benches/compare.py --prep. VTK reports no deviation figures; mcube's report carries them,
so the comparison favours VTK.

The smoothing does not normalise coordinates (benches/prep.py does): on its output with
NormalizeCoordinatesOn, vtkQuadricDecimation stops after removing under 0.5 % of the
triangles (VTK 9.7.2, the ct phantom and its first 64 slices alike), so the file would
not be a decimated mesh at all.

Usage: python benches/vtk_prep_pipeline.py RAW X,Y,Z DTYPE SX,SY,SZ ISO OUT
"""

import sys

import vtk

from vtk_pipeline import flying_edges, image_from_raw, write_stl

if __name__ == "__main__":
    raw, dims, dtype, spacing, iso, out = sys.argv[1:7]
    image = image_from_raw(raw, dims, dtype, spacing)
    fe = flying_edges(lambda f: f.SetInputData(image), iso)
    smooth = vtk.vtkWindowedSincPolyDataFilter()
    smooth.SetInputConnection(fe.GetOutputPort())
    smooth.SetNumberOfIterations(20)
    smooth.SetPassBand(0.1)
    smooth.BoundarySmoothingOff()
    smooth.FeatureEdgeSmoothingOff()
    smooth.NonManifoldSmoothingOn()
    smooth.NormalizeCoordinatesOff()
    decimate = vtk.vtkQuadricDecimation()
    decimate.SetInputConnection(smooth.GetOutputPort())
    decimate.SetTargetReduction(0.9)
    write_stl(decimate, out)
