cmake_minimum_required(VERSION 3.18)
project(exodyn LANGUAGES CXX)

# Package data: the leg models in urdf/ are installed inside the exodyn package so that a
# non-editable install finds them (exodyn/_data/urdf).
install(DIRECTORY urdf/ DESTINATION exodyn/_data/urdf FILES_MATCHING PATTERN "*.urdf")
