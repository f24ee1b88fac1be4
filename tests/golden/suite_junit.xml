<?xml version='1.0' encoding='utf-8'?>
<testsuites name="rig.paper" time="54.057" tests="40" failures="7" errors="0">
  <testsuite name="rig.paper" time="54.057" timestamp="2026-01-01T12:00:00" hostname="HOST" id="0" tests="40" failures="7" errors="0" skipped="0">
    <properties>
      <property name="rig.version" value="V" />
      <property name="python.version" value="V" />
      <property name="numpy.version" value="V" />
      <property name="numba.version" value="V" />
      <property name="python-can.version" value="V" />
      <property name="suite.source" value="profiles/paper/suite.yaml" />
      <property name="seed" value="1" />
      <property name="controllers" value="drc,arc,arnnc,arnnc_plus,baseline" />
      <property name="overrides" value="" />
      <property name="interrupted" value="False" />
      <property name="interrupted_by" value="" />
      <property name="dut" value="SN-0042" />
      <property name="operator" value="alice" />
      <property name="station" value="" />
    </properties>
    <testcase classname="rig.paper.step" name="drc" time="20.654">
      <system-out>record: TMP/step_drc
outcome = PASS
record = TMP/step_drc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 7.9990000000000006
metric.s1m_mm = 2.08716200269278
metric.s1r_pct = 1.5902985931570843
metric.s1rms_mm = 1.4312687338413759
metric.true_s1rms_mm = 1.4319379765435718</system-out>
    </testcase>
    <testcase classname="rig.paper.step" name="arc" time="20.808">
      <system-out>record: TMP/step_arc
outcome = PASS
record = TMP/step_arc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 7.9990000000000006
metric.s1m_mm = 3.1002369920684334
metric.s1r_pct = 1.1662205326013495
metric.s1rms_mm = 1.0495984793412145
metric.true_s1rms_mm = 1.0492486763417412</system-out>
    </testcase>
    <testcase classname="rig.paper.step" name="arnnc" time="1.673">
      <system-out>record: TMP/step_arnnc
outcome = PASS
record = TMP/step_arnnc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 35.834
metric.s1m_mm = 1.2891675423042093
metric.s1r_pct = 0.35415126529111035
metric.s1rms_mm = 0.3187361387619993
metric.true_s1rms_mm = 0.31794915488342645</system-out>
    </testcase>
    <testcase classname="rig.paper.step" name="arnnc_plus" time="1.591">
      <system-out>record: TMP/step_arnnc_plus
outcome = PASS
record = TMP/step_arnnc_plus
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 7.9990000000000006
metric.s1m_mm = 0.592490057955114
metric.s1r_pct = 0.1591531946687801
metric.s1rms_mm = 0.1432378752019021
metric.true_s1rms_mm = 0.14184988747352006</system-out>
    </testcase>
    <testcase classname="rig.paper.step" name="baseline" time="2.396">
      <system-out>record: TMP/step_baseline
outcome = PASS
record = TMP/step_baseline
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 7.9990000000000006
metric.s1m_mm = 1.5464275087247876
metric.s1r_pct = 0.3619678142024545
metric.s1rms_mm = 0.32577103278220904
metric.true_s1rms_mm = 0.32481653961097856</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="drc" time="1.307">
      <failure type="FAIL" message="s1rms_mm = 1.456, expected &lt;= 0.82; s1m_mm = 4.791, expected &lt;= 3.19">s1rms_mm = 1.456, expected &lt;= 0.82; s1m_mm = 4.791, expected &lt;= 3.19</failure>
      <system-out>record: TMP/sine_0125hz_drc
outcome = FAIL
record = TMP/sine_0125hz_drc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 7.9990000000000006
metric.s1m_mm = 4.791006472777817
metric.s1r_pct = 1.6178240376773203
metric.s1rms_mm = 1.4560416339095883
metric.true_s1rms_mm = 1.4564655776362991</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="arc" time="1.307">
      <system-out>record: TMP/sine_0125hz_arc
outcome = PASS
record = TMP/sine_0125hz_arc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 7.9990000000000006
metric.s1m_mm = 2.625000000000002
metric.s1r_pct = 0.8606628736671671
metric.s1rms_mm = 0.7745965863004504
metric.true_s1rms_mm = 0.7742608463250201</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="arnnc" time="1.236">
      <system-out>record: TMP/sine_0125hz_arnnc
outcome = PASS
record = TMP/sine_0125hz_arnnc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 11.959
metric.s1m_mm = 2.1330968111710895
metric.s1r_pct = 0.5503492124798398
metric.s1rms_mm = 0.49531429123185583
metric.true_s1rms_mm = 0.49561410838553777</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="arnnc_plus" time="1.363">
      <system-out>record: TMP/sine_0125hz_arnnc_plus
outcome = PASS
record = TMP/sine_0125hz_arnnc_plus
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 8.348
metric.s1m_mm = 0.582986981067804
metric.s1r_pct = 0.12285915777823847
metric.s1rms_mm = 0.11057324200041463
metric.true_s1rms_mm = 0.10825546917839682</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_0125hz" name="baseline" time="1.026">
      <system-out>record: TMP/sine_0125hz_baseline
outcome = PASS
record = TMP/sine_0125hz_baseline
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 7.9990000000000006
metric.s1m_mm = 2.243315662336376
metric.s1r_pct = 0.5034428211770332
metric.s1rms_mm = 0.45309853905932984
metric.true_s1rms_mm = 0.45266425050599296</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="drc" time="1.438">
      <system-out>record: TMP/sine_025hz_drc
outcome = PASS
record = TMP/sine_025hz_drc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 2.5610525376530413
metric.s1r_pct = 1.0173150201694003
metric.s1rms_mm = 0.9155835181524602
metric.true_s1rms_mm = 0.9151042417586498</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="arc" time="1.467">
      <system-out>record: TMP/sine_025hz_arc
outcome = PASS
record = TMP/sine_025hz_arc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 1.5881163355813965
metric.s1r_pct = 0.4757462159583767
metric.s1rms_mm = 0.42817159436253904
metric.true_s1rms_mm = 0.4273447146775704</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="arnnc" time="1.338">
      <system-out>record: TMP/sine_025hz_arnnc
outcome = PASS
record = TMP/sine_025hz_arnnc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 31.985
metric.s1m_mm = 1.0445594353891279
metric.s1r_pct = 0.1940153032787154
metric.s1rms_mm = 0.17461377295084388
metric.true_s1rms_mm = 0.17319961928997468</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="arnnc_plus" time="1.361">
      <system-out>record: TMP/sine_025hz_arnnc_plus
outcome = PASS
record = TMP/sine_025hz_arnnc_plus
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 30.069
metric.s1m_mm = 0.5300476400105225
metric.s1r_pct = 0.09216728554164794
metric.s1rms_mm = 0.08295055698748315
metric.true_s1rms_mm = 0.07945531339512889</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_025hz" name="baseline" time="1.343">
      <system-out>record: TMP/sine_025hz_baseline
outcome = PASS
record = TMP/sine_025hz_baseline
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 1.9175095572521865
metric.s1r_pct = 0.5473305954894724
metric.s1rms_mm = 0.49259753594052513
metric.true_s1rms_mm = 0.4922088751184991</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="drc" time="0.952">
      <system-out>record: TMP/sine_05hz_drc
outcome = PASS
record = TMP/sine_05hz_drc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 1.999
metric.s1m_mm = 1.9561395098077612
metric.s1r_pct = 1.1410171506232347
metric.s1rms_mm = 1.0269154355609111
metric.true_s1rms_mm = 1.0265161973676518</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="arc" time="0.812">
      <system-out>record: TMP/sine_05hz_arc
outcome = PASS
record = TMP/sine_05hz_arc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 1.999
metric.s1m_mm = 0.9647158750390045
metric.s1r_pct = 0.4025575494652125
metric.s1rms_mm = 0.36230179451869127
metric.true_s1rms_mm = 0.36139082629186176</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="arnnc" time="1.152">
      <system-out>record: TMP/sine_05hz_arnnc
outcome = PASS
record = TMP/sine_05hz_arnnc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 12.793000000000001
metric.s1m_mm = 0.8466763007559108
metric.s1r_pct = 0.26235773733842843
metric.s1rms_mm = 0.2361219636045856
metric.true_s1rms_mm = 0.2347094282875725</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="arnnc_plus" time="0.929">
      <system-out>record: TMP/sine_05hz_arnnc_plus
outcome = PASS
record = TMP/sine_05hz_arnnc_plus
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 7.543
metric.s1m_mm = 0.5556989765447273
metric.s1r_pct = 0.1550548572311713
metric.s1rms_mm = 0.13954937150805416
metric.true_s1rms_mm = 0.13752446966350645</system-out>
    </testcase>
    <testcase classname="rig.paper.sine_05hz" name="baseline" time="0.848">
      <system-out>record: TMP/sine_05hz_baseline
outcome = PASS
record = TMP/sine_05hz_baseline
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 1.999
metric.s1m_mm = 2.079913533436284
metric.s1r_pct = 0.8719572494092992
metric.s1rms_mm = 0.7847615244683693
metric.true_s1rms_mm = 0.7841924761750814</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="drc" time="1.659">
      <failure type="FAIL" message="s1rms_mm = 11.23, expected &lt;= 1.88; s1m_mm = 14.22, expected &lt;= 4.77">s1rms_mm = 11.23, expected &lt;= 1.88; s1m_mm = 14.22, expected &lt;= 4.77</failure>
      <system-out>record: TMP/load_5kg_drc
outcome = FAIL
record = TMP/load_5kg_drc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 14.221844081683393
metric.s1r_pct = 12.472568048936484
metric.s1rms_mm = 11.225311244042835
metric.true_s1rms_mm = 11.225325134928273</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="arc" time="1.209">
      <failure type="FAIL" message="s1rms_mm = 5.663, expected &lt;= 1.88; s1m_mm = 7.419, expected &lt;= 4.77">s1rms_mm = 5.663, expected &lt;= 1.88; s1m_mm = 7.419, expected &lt;= 4.77</failure>
      <system-out>record: TMP/load_5kg_arc
outcome = FAIL
record = TMP/load_5kg_arc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 7.419323233817568
metric.s1r_pct = 6.29184443697631
metric.s1rms_mm = 5.6626599932786785
metric.true_s1rms_mm = 5.6623015028283525</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="arnnc" time="1.175">
      <failure type="FAIL" message="s1rms_mm = 2.445, expected &lt;= 1.88">s1rms_mm = 2.445, expected &lt;= 1.88</failure>
      <system-out>record: TMP/load_5kg_arnnc
outcome = FAIL
record = TMP/load_5kg_arnnc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 6.619
metric.s1m_mm = 4.566006472777828
metric.s1r_pct = 2.7162030202504064
metric.s1rms_mm = 2.444582718225366
metric.true_s1rms_mm = 2.4444127294490405</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="arnnc_plus" time="1.362">
      <system-out>record: TMP/load_5kg_arnnc_plus
outcome = PASS
record = TMP/load_5kg_arnnc_plus
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 4.657
metric.s1m_mm = 0.4224055585444475
metric.s1r_pct = 0.08356569131306343
metric.s1rms_mm = 0.07520912218175708
metric.true_s1rms_mm = 0.07093490755936738</system-out>
    </testcase>
    <testcase classname="rig.paper.load_5kg" name="baseline" time="1.380">
      <system-out>record: TMP/load_5kg_baseline
outcome = PASS
record = TMP/load_5kg_baseline
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 1.9631163355815913
metric.s1r_pct = 0.5416991848766789
metric.s1rms_mm = 0.487529266389011
metric.true_s1rms_mm = 0.4873980354206812</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="drc" time="1.149">
      <failure type="FAIL" message="s1rms_mm = 17.19, expected &lt;= 2.31; s1m_mm = 21.07, expected &lt;= 5.41">s1rms_mm = 17.19, expected &lt;= 2.31; s1m_mm = 21.07, expected &lt;= 5.41</failure>
      <system-out>record: TMP/load_8kg_drc
outcome = FAIL
record = TMP/load_8kg_drc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 21.07481403866955
metric.s1r_pct = 19.102605002432433
metric.s1rms_mm = 17.19234450218919
metric.true_s1rms_mm = 17.192880197523625</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="arc" time="1.161">
      <failure type="FAIL" message="s1rms_mm = 10.21, expected &lt;= 2.31; s1m_mm = 12.64, expected &lt;= 5.41">s1rms_mm = 10.21, expected &lt;= 2.31; s1m_mm = 12.64, expected &lt;= 5.41</failure>
      <system-out>record: TMP/load_8kg_arc
outcome = FAIL
record = TMP/load_8kg_arc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 12.64317714479167
metric.s1r_pct = 11.34289976557254
metric.s1rms_mm = 10.208609789015286
metric.true_s1rms_mm = 10.209032198703605</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="arnnc" time="1.353">
      <failure type="FAIL" message="s1rms_mm = 6.894, expected &lt;= 2.31; s1m_mm = 9.611, expected &lt;= 5.41">s1rms_mm = 6.894, expected &lt;= 2.31; s1m_mm = 9.611, expected &lt;= 5.41</failure>
      <system-out>record: TMP/load_8kg_arnnc
outcome = FAIL
record = TMP/load_8kg_arnnc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 3.999
metric.s1m_mm = 9.610510192662652
metric.s1r_pct = 7.6595596818206975
metric.s1rms_mm = 6.893603713638628
metric.true_s1rms_mm = 6.893790908194077</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="arnnc_plus" time="1.449">
      <system-out>record: TMP/load_8kg_arnnc_plus
outcome = PASS
record = TMP/load_8kg_arnnc_plus
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 28.075
metric.s1m_mm = 0.4556132616650721
metric.s1r_pct = 0.08394062919290349
metric.s1rms_mm = 0.07554656627361314
metric.true_s1rms_mm = 0.07136683151115401</system-out>
    </testcase>
    <testcase classname="rig.paper.load_8kg" name="baseline" time="1.307">
      <system-out>record: TMP/load_8kg_baseline
outcome = PASS
record = TMP/load_8kg_baseline
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 4.128
metric.s1m_mm = 2.008038988436156
metric.s1r_pct = 0.5420060797444591
metric.s1rms_mm = 0.4878054717700132
metric.true_s1rms_mm = 0.4874385671652654</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="drc" time="1.348">
      <system-out>record: TMP/disturbance_step_drc
outcome = PASS
record = TMP/disturbance_step_drc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 28.049
metric.s1m_mm = 2.616006472777821
metric.s1r_pct = 1.0210320183308583
metric.s1rms_mm = 0.9189288164977725
metric.true_s1rms_mm = 0.91875005708344</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="arc" time="1.282">
      <system-out>record: TMP/disturbance_step_arc
outcome = PASS
record = TMP/disturbance_step_arc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 28.038
metric.s1m_mm = 1.5485682890750418
metric.s1r_pct = 0.47829388335536877
metric.s1rms_mm = 0.43046449501983186
metric.true_s1rms_mm = 0.43016766317359684</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="arnnc" time="1.336">
      <system-out>record: TMP/disturbance_step_arnnc
outcome = PASS
record = TMP/disturbance_step_arnnc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 32.034
metric.s1m_mm = 1.2806132616650645
metric.s1r_pct = 0.23308956612024054
metric.s1rms_mm = 0.20978060950821648
metric.true_s1rms_mm = 0.20832854953438054</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="arnnc_plus" time="1.440">
      <system-out>record: TMP/disturbance_step_arnnc_plus
outcome = PASS
record = TMP/disturbance_step_arnnc_plus
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 28.954
metric.s1m_mm = 0.8474943996297363
metric.s1r_pct = 0.13019878976041538
metric.s1rms_mm = 0.11717891078437383
metric.true_s1rms_mm = 0.11490796557072405</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_step" name="baseline" time="1.002">
      <system-out>record: TMP/disturbance_step_baseline
outcome = PASS
record = TMP/disturbance_step_baseline
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 28.012
metric.s1m_mm = 1.9175095572521865
metric.s1r_pct = 0.5473272969892939
metric.s1rms_mm = 0.49259456729036455
metric.true_s1rms_mm = 0.49223468513677765</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="drc" time="1.095">
      <system-out>record: TMP/disturbance_sine_drc
outcome = PASS
record = TMP/disturbance_sine_drc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 27.703
metric.s1m_mm = 2.616006472777821
metric.s1r_pct = 1.0205270399509514
metric.s1rms_mm = 0.9184743359558564
metric.true_s1rms_mm = 0.9181217500974241</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="arc" time="1.220">
      <system-out>record: TMP/disturbance_sine_arc
outcome = PASS
record = TMP/disturbance_sine_arc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 28.299
metric.s1m_mm = 1.5881163355813965
metric.s1r_pct = 0.4713666370055718
metric.s1rms_mm = 0.4242299733050146
metric.true_s1rms_mm = 0.4236121214493904</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="arnnc" time="1.304">
      <system-out>record: TMP/disturbance_sine_arnnc
outcome = PASS
record = TMP/disturbance_sine_arnnc
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 30.005
metric.s1m_mm = 1.6482234770523325
metric.s1r_pct = 0.48292787708128937
metric.s1rms_mm = 0.4346350893731605
metric.true_s1rms_mm = 0.43387842926102616</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="arnnc_plus" time="1.387">
      <system-out>record: TMP/disturbance_sine_arnnc_plus
outcome = PASS
record = TMP/disturbance_sine_arnnc_plus
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 30.269000000000002
metric.s1m_mm = 0.6537346480524342
metric.s1r_pct = 0.14233381323324074
metric.s1rms_mm = 0.12810043190991666
metric.true_s1rms_mm = 0.1258706012761281</system-out>
    </testcase>
    <testcase classname="rig.paper.disturbance_sine" name="baseline" time="1.075">
      <system-out>record: TMP/disturbance_sine_baseline
outcome = PASS
record = TMP/disturbance_sine_baseline
seed = 1
dut = SN-0042
operator = alice
station = 
metric.convergence_s = 25.526
metric.s1m_mm = 1.9175095572521865
metric.s1r_pct = 0.5472892442055172
metric.s1rms_mm = 0.4925603197849654
metric.true_s1rms_mm = 0.4920231757297517</system-out>
    </testcase>
    <system-out />
    <system-err />
  </testsuite>
</testsuites>