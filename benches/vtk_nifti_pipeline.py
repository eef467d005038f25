"""The VTK equivalent of `mcube IN.nii.gz --iso ISO -o OUT.stl`: vtkNIFTIImageReader,
vtkFlyingEdges3D at the iso value, binary STL. Used by benches/compare.py.

Usage: python benches/vtk_nifti_pipeline.py IN.nii.gz ISO OUT
"""

import sys

import vtk

path, iso, out = sys.argv[1:4]
reader = vtk.vtkNIFTIImageReader()
reader.SetFileName(path)
fe = vtk.vtkFlyingEdges3D()
fe.SetInputConnection(reader.GetOutputPort())
fe.SetValue(0, float(iso))
fe.ComputeNormalsOff()
fe.ComputeGradientsOff()
fe.ComputeScalarsOff()
writer = vtk.vtkSTLWriter()
writer.SetInputConnection(fe.GetOutputPort())
writer.SetFileTypeToBinary()
writer.SetFileName(out)
writer.Write()
