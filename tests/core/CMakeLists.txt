pigstream_test(rotation_test SOURCES rotation_test.cpp LIBS pigstream::core)
pigstream_test(status_test SOURCES status_test.cpp LIBS pigstream::core)
pigstream_test(nexus_test SOURCES nexus_test.cpp LIBS pigstream::core)
pigstream_test(model_test SOURCES model_test.cpp LIBS pigstream::core)
pigstream_test(pipeline_test SOURCES pipeline_test.cpp LIBS pigstream::core)
pigstream_test(golden_test SOURCES golden_test.cpp LIBS pigstream::core pigstream::protocol nlohmann_json::nlohmann_json LABELS refdata)

# Issue 3's acceptance runs: pigstream-process on blanked copies of the Nexus files,
# checked by pigcheck.py (skipped without the reference data or python3+numpy).
set(_nexus_cases
  "TestFilesWalking|cadop-pyCGM/Test_Files/Static_trial.c3d|cadop-pyCGM/Test_Files/Movement_trial.c3d|cadop-pyCGM/Test_Files/Test.vsk|off"
  "TestFilesStatic|cadop-pyCGM/Test_Files/Static_trial.c3d|cadop-pyCGM/Test_Files/Static_trial.c3d|cadop-pyCGM/Test_Files/Test.vsk|off"
  "59993FrameStatic|cadop-pyCGM/59993_Frame/59993_Frame_Static.c3d|cadop-pyCGM/59993_Frame/59993_Frame_Static.c3d|cadop-pyCGM/59993_Frame/59993_Frame_SM.vsk|off"
  "RomSampleStatic|cadop-pyCGM/ROM/Sample_Static.c3d|cadop-pyCGM/ROM/Sample_Static.c3d|cadop-pyCGM/ROM/Sample_SM.vsk|off"
  "Sample2RoboStatic|cadop-pyCGM/Sample_2/RoboStatic.c3d|cadop-pyCGM/Sample_2/RoboStatic.c3d|cadop-pyCGM/Sample_2/RoboSM.vsk|auto")
if(NOT PIGSTREAM_PYTHON3_NUMPY)
  set(_nexus_cases "")  # said by tests/CMakeLists.txt
endif()
foreach(_case IN LISTS _nexus_cases)
  string(REPLACE "|" ";" _f "${_case}")
  list(GET _f 0 _name)
  list(GET _f 1 _static)
  list(GET _f 2 _trial)
  list(GET _f 3 _vsk)
  list(GET _f 4 _head)
  add_test(NAME NexusAcceptance.${_name}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/nexus_acceptance.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
            ${PIGSTREAM_REFDATA} ${_static} ${_trial} ${_vsk} --head-offset ${_head})
  set_tests_properties(NexusAcceptance.${_name} PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300
    LABELS "refdata")
endforeach()
# Issue 15: biofeedback targets, causal smoothing, short-gap filling.
pigstream_test(targets_test SOURCES targets_test.cpp LIBS pigstream::core)
pigstream_test(filter_test SOURCES filter_test.cpp LIBS pigstream::core)
pigstream_test(gaps_test SOURCES gaps_test.cpp LIBS pigstream::core pigstream::protocol LABELS refdata)
